# Registration on the development cases made by independent software
# (../shared/cases beside the checkout: a real patient CT and a synthetic
# spine, imaged by a simulator that shares no code with SpineReg). A few fixed
# starts per case through `spinereg evaluate`, the same protocol as the
# 20-start tables (docs/results/ultrasound.md); each test fails when the success rate
# or the accuracy of the successes drops below its bound. CTest label
# shared-data. Without the cases (a checkout on its own) the tests report
# themselves skipped.
if(NOT BUILD_TESTING OR NOT TARGET spinereg)
  return()
endif()
set(SPINEREG_SHARED_CASES "${PROJECT_SOURCE_DIR}/../shared/cases" CACHE PATH
  "Directory of the independent development cases (dev_us, dev_phantom_us, ...)")

# DICOM input: the real CT slices of ../shared/data render the DRR that the
# same CT converted to NIfTI renders.
set(SPINEREG_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH
  "Directory of the real data (totalseg-dicom-ct, ...)")
add_test(NAME SpineReg.SharedData.DICOMSeriesDRR
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_dicom_drr.sh $<TARGET_FILE:spinereg>
          ${SPINEREG_SHARED_DATA}/totalseg-dicom-ct/dicom ${CMAKE_CURRENT_BINARY_DIR}/DICOMSeriesDRR)
set_tests_properties(SpineReg.SharedData.DICOMSeriesDRR PROPERTIES LABELS "shared-data" SKIP_RETURN_CODE 77)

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

# Groupwise (one block per vertebra of the ultrasound's us_levels, the springs
# resting in the CT's own shape, the library's defaults), two random starts
# each (seed 1) after the rigid step: the spine bent after the CT (dev_curved)
# and vertebrae moved inside still tissue (dev_groupwise). The rigid row fails
# on both (the rigid pose leaves 4-8 mm); the groupwise row must succeed on
# both starts with the successes' mean TRE bounded. From the true global pose
# every vertebra must end under 1.5 mm on dev_groupwise (0.59 / 0.76 / 0.74 mm;
# L3 ended at 2.96 mm while the background kept each vertebra's tissue shell,
# and with it the bone's partial-volume rim, at the rigid pose) and under
# 2.0 mm on dev_curved (its L2 ends at 1.76 mm, 2.5 mm without the patches'
# bone-echo feature).
spinereg_shared_case_test(Groupwise.CurvedSpine groupwise dev_curved 2 2 2.0 --sigmas 1)
spinereg_shared_case_test(Groupwise.MovedVertebrae groupwise dev_groupwise 2 2 1.2 --sigmas 1)
spinereg_shared_case_test(Groupwise.CurvedSpineFromTruth groupwise dev_curved 1 1 1.5 --max-vertebra-tre 2.0 --sigmas 1
  --range-mm 0 --range-deg 0)
spinereg_shared_case_test(Groupwise.MovedVertebraeFromTruth groupwise dev_groupwise 1 1 1.0 --max-vertebra-tre 1.5
  --sigmas 1 --range-mm 0 --range-deg 0)

# The Gaussian route (RadGS-Reg: prior refinement against the biplanar X-rays,
# then 3D/3D), three random starts per vertebra (seed 1), every one must
# succeed (mTRE over the vertebra's voxels under 2 mm) with a mean bbox-TRE of
# the successes under 1.5 mm; from the true pose under 1 mm. The X-rays show
# the whole body (neighbours, bowel gas, anatomy outside the CT).
foreach(level L1 L3 L5)
  spinereg_shared_case_test(Gaussian.RealCT${level} gaussian dev_xray 3 3 1.5 --level ${level} --threads 2)
endforeach()
spinereg_shared_case_test(Gaussian.SyntheticSpineL3 gaussian dev_phantom_xray 3 3 1.5 --level L3 --threads 2)
spinereg_shared_case_test(Gaussian.RealCTFromTruth gaussian dev_xray 1 1 1.0 --level L3 --threads 2 --range-mm 0
  --range-deg 0)
spinereg_shared_case_test(Gaussian.SyntheticSpineFromTruth gaussian dev_phantom_xray 1 1 1.0 --level L3 --threads 2
  --range-mm 0 --range-deg 0)

# Biplanar 2D/3D registration of one vertebra (the library's defaults, three
# random starts each, seed 1): VGC and VGR must succeed on every start (mean
# bbox-TRE under 2 mm) with the successes' mean under 1.5 mm. From the true
# pose, on every vertebra of both cases: success, and the mTRE over the
# vertebra's voxels under 1 mm (the bbox-TRE, over the box's far corners, is
# up to 1.7 mm there: a rotation error of about 1 deg;
# docs/results/xray.md).
foreach(method vgc vgr)
  spinereg_shared_case_test(XRay.RealCT.${method} xray dev_xray 3 3 1.5 --method ${method} --level L3 --threads 2)
  spinereg_shared_case_test(XRay.SyntheticSpine.${method} xray dev_phantom_xray 3 3 1.5 --method ${method} --level L3
    --threads 2)
  foreach(level L1 L2 L3 L4 L5)
    spinereg_shared_case_test(XRay.RealCTFromTruth.${method}.${level} xray dev_xray 1 1 2.0 --max-voxel-tre 1.0
      --method ${method} --level ${level} --threads 2 --range-mm 0 --range-deg 0)
  endforeach()
  spinereg_shared_case_test(XRay.SyntheticSpineFromTruth.${method} xray dev_phantom_xray 1 1 2.0 --max-voxel-tre 1.0
    --method ${method} --level L3 --threads 2 --range-mm 0 --range-deg 0)
endforeach()
# VGR's capture by VGC's coarse stages (VGRCaptureWithVGC): all 20 starts of
# the real CT's L2, two of which VGR's own first stage left 2.1 and 2.5 mm off.
spinereg_shared_case_test(XRay.RealCT.vgr.L2AllStarts xray dev_xray 20 20 1.5 --method vgr --level L2 --threads 2)
# The wrong-level check (off by default, --level-check) on the 20 starts of
# the synthetic spine's L3, where one VGC start without it ends on L2 (32 mm):
# all 20 must succeed.
spinereg_shared_case_test(XRay.SyntheticSpine.vgc.LevelCheck xray dev_phantom_xray 20 20 1.5 --method vgc --level L3
  --threads 2 --level-check)

# SpineReg's X-ray simulator on the real patient CT of ../shared/data (3 mm
# voxels, TotalSegmentator labels): the X-rays image the whole abdomen, the
# CT handed to the registration is cropped 30 mm across the spine. Three
# random starts of L3 each (seed 1), every one must succeed with the
# successes' mean bbox-TRE under 1.5 mm. VGC fails there on the CT's own 3 mm
# grid (0 of 20 starts, 2.1-3.9 mm; from the truth 3.8 mm): the CT is
# resampled to 1.5 mm before its gradient (MaximumCTSpacingMM).
function(spinereg_ct_phantom_test name mode trials minSuccesses maxTRE)
  add_test(NAME SpineReg.SharedData.${name}
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_ct_phantom.sh $<TARGET_FILE:spinereg>
            ${SPINEREG_SHARED_DATA}/totalseg-lumbar-ct/example_ct.nii.gz
            ${SPINEREG_SHARED_DATA}/totalseg-lumbar-ct/vertebrae_labels_T11-S1.nii.gz
            ${CMAKE_CURRENT_BINARY_DIR}/${name} ${mode} ${trials} ${minSuccesses} ${maxTRE} ${ARGN})
  set_tests_properties(SpineReg.SharedData.${name} PROPERTIES LABELS "shared-data;integration" TIMEOUT 900
    SKIP_RETURN_CODE 77)
endfunction()
foreach(method vgc vgr)
  spinereg_ct_phantom_test(XRay.OwnSimulatorRealCT.${method} xray 3 3 1.5 --method ${method} --level L3 --threads 2)
endforeach()

# The groupwise evaluation with one varying block (GroupwiseLC2Metric::
# SetVaryingBlock, the vertebra-wise level's) gives the whole evaluation's
# values, bit for bit, at poses of the middle vertebra on a real case.
if(TARGET spinereg_gw_bench)
  add_test(NAME SpineReg.SharedData.GroupwiseVaryingBlockEqualsWholeEvaluation
    COMMAND spinereg_gw_bench ${SPINEREG_SHARED_CASES}/dev_curved --evaluations 6)
  set_tests_properties(SpineReg.SharedData.GroupwiseVaryingBlockEqualsWholeEvaluation PROPERTIES
    LABELS "shared-data" SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()
