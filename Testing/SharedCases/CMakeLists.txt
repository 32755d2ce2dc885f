# Registration on the development cases made by independent software
# (../shared/cases beside the checkout: a real patient CT and a synthetic
# spine, imaged by a simulator that shares no code with SpineReg). A few fixed
# starts per case through `spinereg evaluate`, the same protocol as the
# 20-start tables (docs/ultrasound.md); each test fails when the success rate
# or the accuracy of the successes drops below its bound. CTest label
# shared-data. Without the cases (a checkout on its own) the tests report
# themselves skipped.
if(NOT BUILD_TESTING OR NOT TARGET spinereg)
  return()
endif()
set(SPINEREG_SHARED_CASES "${PROJECT_SOURCE_DIR}/../shared/cases" CACHE PATH
  "Directory of the independent development cases (dev_us, dev_phantom_us, ...)")

# spinereg_shared_case_test(NAME MODE CASE TRIALS MIN_SUCCESSES MAX_MEAN_TRE_MM [extra evaluate options...])
function(spinereg_shared_case_test name mode case trials minSuccesses maxTRE)
  add_test(NAME SpineReg.SharedData.${name}
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_evaluate.sh $<TARGET_FILE:spinereg> ${mode}
            ${SPINEREG_SHARED_CASES}/${case} ${CMAKE_CURRENT_BINARY_DIR}/${name} ${trials} ${minSuccesses} ${maxTRE}
            ${ARGN})
  set_tests_properties(SpineReg.SharedData.${name} PROPERTIES LABELS "shared-data;integration" TIMEOUT 900
    SKIP_RETURN_CODE 77)
endfunction()

# Rigid LC2, three random +-10 mm / +-10 deg starts each (seed 1), every one must
# succeed with a mean bbox-TRE of the successes under 1.5 mm; and the true pose
# as the start (range 0) must end under 1 mm.
spinereg_shared_case_test(RigidUltrasound.RealCT us dev_us 3 3 1.5)
spinereg_shared_case_test(RigidUltrasound.SyntheticSpine us dev_phantom_us 3 3 1.5)
spinereg_shared_case_test(RigidUltrasound.RealCTFromTruth us dev_us 1 1 1.0 --range-mm 0 --range-deg 0)
spinereg_shared_case_test(RigidUltrasound.SyntheticSpineFromTruth us dev_phantom_us 1 1 1.0 --range-mm 0 --range-deg 0)
