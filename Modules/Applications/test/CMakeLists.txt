# Command-line tests: every bad input gets one error line, a non-zero exit and
# no output file; good inputs produce their files.
set(_check ${CMAKE_CURRENT_SOURCE_DIR}/spinereg_cli_check.sh)
set(_w ${CMAKE_CURRENT_BINARY_DIR}/cli)
file(MAKE_DIRECTORY ${_w})
set(_sr $<TARGET_FILE:spinereg>)

function(spinereg_cli_test name mode out)
  add_test(NAME SpineRegApplications.CLI.${name} COMMAND bash ${_check} ${mode} ${out} -- ${ARGN})
  set_tests_properties(SpineRegApplications.CLI.${name} PROPERTIES LABELS "cli")
endfunction()

spinereg_cli_test(Help ok - ${_sr} --help)
spinereg_cli_test(UnknownCommand fail - ${_sr} frobnicate)
spinereg_cli_test(GeometryAP ok ${_w}/view_ap.json ${_sr} geometry --out ${_w}/view_ap.json --size 64,48 --spacing 1,1)
spinereg_cli_test(GeometryMatrix ok ${_w}/view_m.json ${_sr} geometry --out ${_w}/view_m.json --size 512,256 --spacing 0.5,0.5
  --matrix "2000,0,255.5,0,0,2000,127.5,0,0,0,1,0")
spinereg_cli_test(GeometryBadSID fail ${_w}/bad.json ${_sr} geometry --out ${_w}/bad.json --sad 800 --sid 700)
spinereg_cli_test(GeometryBadSpacing fail ${_w}/bad.json ${_sr} geometry --out ${_w}/bad.json --spacing 0,1)
spinereg_cli_test(GeometryNaN fail ${_w}/bad.json ${_sr} geometry --out ${_w}/bad.json --angle nan)
spinereg_cli_test(GeometrySingularMatrix fail ${_w}/bad.json ${_sr} geometry --out ${_w}/bad.json --matrix "1,0,0,0,1,0,0,0,0,0,0,1")
spinereg_cli_test(GeometryUnknownOption fail ${_w}/bad.json ${_sr} geometry --out ${_w}/bad.json --flux 3)
spinereg_cli_test(GeometryMissingOut fail - ${_sr} geometry --angle 90)
spinereg_cli_test(GeometryUnwritable fail ${_w}/no-such-dir/v.json ${_sr} geometry --out ${_w}/no-such-dir/v.json)

# A small phantom case, then DRRs on it; later tests use its files.
spinereg_cli_test(PhantomSmall ok ${_w}/case/truth.json ${_sr} phantom --out ${_w}/case --size small --seed 3)
set_tests_properties(SpineRegApplications.CLI.PhantomSmall PROPERTIES FIXTURES_SETUP cli_case)
spinereg_cli_test(PhantomBadLevels fail ${_w}/bad_case/truth.json ${_sr} phantom --out ${_w}/bad_case --size small --levels L7-L9)
spinereg_cli_test(PhantomHalfPerturb fail ${_w}/bad_case/truth.json ${_sr} phantom --out ${_w}/bad_case --size small --perturb-mm 2)
spinereg_cli_test(PhantomBadSeed fail ${_w}/bad_case/truth.json ${_sr} phantom --out ${_w}/bad_case --seed -4)

foreach(_m siddon trilinear)
  spinereg_cli_test(DRR_${_m} ok ${_w}/drr_${_m}.mha ${_sr} drr --ct ${_w}/case/ct.nii.gz --view ${_w}/case/view_ap.json
    --out ${_w}/drr_${_m}.mha --method ${_m})
  set_tests_properties(SpineRegApplications.CLI.DRR_${_m} PROPERTIES FIXTURES_REQUIRED cli_case)
endforeach()
file(WRITE ${_w}/nan_view.json "{\"source\": [0, -700, NaN], \"detector\": {\"origin\": [0,400,0], \"u\": [1,0,0], \"v\": [0,0,-1], \"spacing\": [1,1], \"size\": [8,8]}}")
file(WRITE ${_w}/flat_view.json "{\"source\": [0, 400, 0], \"detector\": {\"origin\": [0,400,0], \"u\": [1,0,0], \"v\": [0,0,-1], \"spacing\": [1,1], \"size\": [8,8]}}")
file(WRITE ${_w}/miss_view.json "{\"source\": [5000, -700, 0], \"detector\": {\"origin\": [5000,400,0], \"u\": [1,0,0], \"v\": [0,0,-1], \"spacing\": [1,1], \"size\": [8,8]}}")
file(WRITE ${_w}/not_an_image.nii.gz "this is not an image")
set(_drr_bad
  "BadMethod\;--ct\;${_w}/case/ct.nii.gz\;--view\;${_w}/case/view_ap.json\;--method\;cubic"
  "MissingCT\;--ct\;${_w}/none.nii.gz\;--view\;${_w}/case/view_ap.json"
  "UnreadableCT\;--ct\;${_w}/not_an_image.nii.gz\;--view\;${_w}/case/view_ap.json"
  "WrongDimension\;--ct\;${_w}/drr_siddon.mha\;--view\;${_w}/case/view_ap.json"
  "NaNView\;--ct\;${_w}/case/ct.nii.gz\;--view\;${_w}/nan_view.json"
  "SourceOnDetector\;--ct\;${_w}/case/ct.nii.gz\;--view\;${_w}/flat_view.json"
  "MissingView\;--ct\;${_w}/case/ct.nii.gz\;--view\;${_w}/none.json"
  "BadStep\;--ct\;${_w}/case/ct.nii.gz\;--view\;${_w}/case/view_ap.json\;--method\;trilinear\;--step\;0"
  "MissingTransform\;--ct\;${_w}/case/ct.nii.gz\;--view\;${_w}/case/view_ap.json\;--transform\;${_w}/none.tfm"
  )
foreach(_case IN LISTS _drr_bad)
  list(GET _case 0 _name)
  list(REMOVE_AT _case 0)
  spinereg_cli_test(DRR${_name} fail ${_w}/drr_bad.mha ${_sr} drr ${_case} --out ${_w}/drr_bad.mha)
  set_tests_properties(SpineRegApplications.CLI.DRR${_name} PROPERTIES FIXTURES_REQUIRED cli_case)
endforeach()
set_tests_properties(SpineRegApplications.CLI.DRRWrongDimension PROPERTIES DEPENDS SpineRegApplications.CLI.DRR_siddon)
spinereg_cli_test(DRRMissesCT fail ${_w}/drr_miss.mha ${_sr} drr --ct ${_w}/case/ct.nii.gz --view ${_w}/miss_view.json --out ${_w}/drr_miss.mha)
set_tests_properties(SpineRegApplications.CLI.DRRMissesCT PROPERTIES FIXTURES_REQUIRED cli_case)
spinereg_cli_test(DemoSmall ok ${_w}/demo/report.html ${_sr} demo --out ${_w}/demo --size small)
