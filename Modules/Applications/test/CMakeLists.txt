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
spinereg_cli_test(PhantomBadCurveChange fail ${_w}/bad_case/truth.json ${_sr} phantom --out ${_w}/bad_case --size small --curve-change 80)
spinereg_cli_test(PhantomCurveJitterAlone fail ${_w}/bad_case/truth.json ${_sr} phantom --out ${_w}/bad_case --size small --curve-jitter 2)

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
# Several views in one process: one DRR per view file stem, each the same file
# as the one-view form writes (same pixels, same writer).
spinereg_cli_test(DRRManyViews ok ${_w}/drr_views/view_lat.mha ${_sr} drr --ct ${_w}/case/ct.nii.gz
  --view ${_w}/case/view_lat.json --view ${_w}/case/view_ap.json --out-dir ${_w}/drr_views)
set_tests_properties(SpineRegApplications.CLI.DRRManyViews PROPERTIES FIXTURES_REQUIRED cli_case)
add_test(NAME SpineRegApplications.CLI.DRRManyViewsEqualOneView
  COMMAND ${CMAKE_COMMAND} -E compare_files ${_w}/drr_siddon.mha ${_w}/drr_views/view_ap.mha)
set_tests_properties(SpineRegApplications.CLI.DRRManyViewsEqualOneView PROPERTIES LABELS "cli"
  DEPENDS "SpineRegApplications.CLI.DRR_siddon;SpineRegApplications.CLI.DRRManyViews")
spinereg_cli_test(DRRMissesCT fail ${_w}/drr_miss.mha ${_sr} drr --ct ${_w}/case/ct.nii.gz --view ${_w}/miss_view.json --out ${_w}/drr_miss.mha)
set_tests_properties(SpineRegApplications.CLI.DRRMissesCT PROPERTIES FIXTURES_REQUIRED cli_case)
spinereg_cli_test(DemoSmall ok ${_w}/demo/report.html ${_sr} demo --out ${_w}/demo --size small)
spinereg_cli_test(DemoBadSize fail ${_w}/demo_bad/report.html ${_sr} demo --out ${_w}/demo_bad --size huge)

# Registration commands on the small case: a real run each, then bad inputs.
spinereg_cli_test(RegisterXRayVGC ok ${_w}/vgc.tfm ${_sr} register-xray --ct ${_w}/case/ct.nii.gz
  --xray ${_w}/case/xray_ap.mha --view ${_w}/case/view_ap.json --xray ${_w}/case/xray_lat.mha --view ${_w}/case/view_lat.json
  --method vgc --out ${_w}/vgc.tfm --report ${_w}/vgc.json)
spinereg_cli_test(RegisterXRayViewCountMismatch fail ${_w}/bad.tfm ${_sr} register-xray --ct ${_w}/case/ct.nii.gz
  --xray ${_w}/case/xray_ap.mha --view ${_w}/case/view_ap.json --xray ${_w}/case/xray_lat.mha --method vgc --out ${_w}/bad.tfm)
spinereg_cli_test(RegisterXRayWrongView fail ${_w}/bad.tfm ${_sr} register-xray --ct ${_w}/case/ct.nii.gz
  --xray ${_w}/case/xray_ap.mha --view ${_w}/view_ap.json --method vgc --out ${_w}/bad.tfm)
spinereg_cli_test(RegisterXRayBadMethod fail ${_w}/bad.tfm ${_sr} register-xray --ct ${_w}/case/ct.nii.gz
  --xray ${_w}/case/xray_ap.mha --view ${_w}/case/view_ap.json --method magic --out ${_w}/bad.tfm)
spinereg_cli_test(RegisterXRayLabelsMismatch fail ${_w}/bad.tfm ${_sr} register-xray --ct ${_w}/case/ct.nii.gz
  --labels ${_w}/case_l3/labels.nii.gz --level L3
  --xray ${_w}/case/xray_ap.mha --view ${_w}/case/view_ap.json --method vgc --out ${_w}/bad.tfm)
spinereg_cli_test(RegisterXRayMissingLevel fail ${_w}/bad.tfm ${_sr} register-xray --ct ${_w}/case/ct.nii.gz
  --labels ${_w}/case/labels.nii.gz --level T4
  --xray ${_w}/case/xray_ap.mha --view ${_w}/case/view_ap.json --method vgc --out ${_w}/bad.tfm)
spinereg_cli_test(RegisterUSRigid ok ${_w}/us.tfm ${_sr} register-us --ct ${_w}/case/ct.nii.gz --us ${_w}/case/us.nii.gz
  --labels ${_w}/case/labels.nii.gz --beam-direction 0,-1,0 --mode rigid --out ${_w}/us.tfm --report ${_w}/us_report.json)
spinereg_cli_test(RegisterUSZeroBeam fail ${_w}/bad.tfm ${_sr} register-us --ct ${_w}/case/ct.nii.gz --us ${_w}/case/us.nii.gz
  --beam-direction 0,0,0 --mode rigid --out ${_w}/bad.tfm)
spinereg_cli_test(RegisterUSBadMode fail ${_w}/bad.tfm ${_sr} register-us --ct ${_w}/case/ct.nii.gz --us ${_w}/case/us.nii.gz
  --beam-direction 0,-1,0 --mode sideways --out ${_w}/bad.tfm)
spinereg_cli_test(RegisterUSRigidOnePlusOne ok ${_w}/us11.tfm ${_sr} register-us --ct ${_w}/case/ct.nii.gz
  --us ${_w}/case/us.nii.gz --labels ${_w}/case/labels.nii.gz --beam-direction 0,-1,0 --mode rigid
  --optimizer one-plus-one --no-level-check --out ${_w}/us11.tfm)
spinereg_cli_test(RegisterUSBadOptimizer fail ${_w}/bad.tfm ${_sr} register-us --ct ${_w}/case/ct.nii.gz
  --us ${_w}/case/us.nii.gz --beam-direction 0,-1,0 --mode rigid --optimizer powell --out ${_w}/bad.tfm)
spinereg_cli_test(EvaluateXRay ok ${_w}/eval.md ${_sr} evaluate xray --data ${_w}/case --trials 2 --out ${_w}/eval.md)
spinereg_cli_test(EvaluateNoMode fail - ${_sr} evaluate --data ${_w}/case)
spinereg_cli_test(EvaluateUnknownMode fail - ${_sr} evaluate frob --data ${_w}/case)
# register-xray with CMA-ES, a bad optimiser; evaluate xray with one view and a bad view list.
spinereg_cli_test(RegisterXRayCMAES ok ${_w}/cmaes.tfm ${_sr} register-xray --ct ${_w}/case/ct.nii.gz
  --xray ${_w}/case/xray_ap.mha --view ${_w}/case/view_ap.json --xray ${_w}/case/xray_lat.mha --view ${_w}/case/view_lat.json
  --method vgc --optimizer cmaes --seed 2 --out ${_w}/cmaes.tfm --report ${_w}/cmaes.json)
spinereg_cli_test(RegisterXRayBadOptimizer fail ${_w}/bad.tfm ${_sr} register-xray --ct ${_w}/case/ct.nii.gz
  --xray ${_w}/case/xray_ap.mha --view ${_w}/case/view_ap.json --method vgc --optimizer simplex --out ${_w}/bad.tfm)
spinereg_cli_test(EvaluateXRaySingleView ok ${_w}/eval_lat.md ${_sr} evaluate xray --data ${_w}/case --views lat --trials 1
  --out ${_w}/eval_lat.md)
spinereg_cli_test(EvaluateXRayBadViews fail ${_w}/eval_bad.md ${_sr} evaluate xray --data ${_w}/case --views oblique
  --trials 1 --out ${_w}/eval_bad.md)
foreach(_t RegisterXRayVGC RegisterXRayViewCountMismatch RegisterXRayWrongView RegisterXRayBadMethod RegisterXRayMissingLevel
    RegisterUSRigid RegisterUSZeroBeam RegisterUSBadMode RegisterUSRigidOnePlusOne RegisterUSBadOptimizer EvaluateXRay
    RegisterXRayCMAES RegisterXRayBadOptimizer EvaluateXRaySingleView EvaluateXRayBadViews)
  set_tests_properties(SpineRegApplications.CLI.${_t} PROPERTIES FIXTURES_REQUIRED cli_case)
endforeach()
spinereg_cli_test(PhantomL3 ok ${_w}/case_l3/labels.nii.gz ${_sr} phantom --out ${_w}/case_l3 --size small --levels L3 --no-ultrasound)
set_tests_properties(SpineRegApplications.CLI.PhantomL3 PROPERTIES FIXTURES_SETUP cli_case_l3)
set_tests_properties(SpineRegApplications.CLI.RegisterXRayLabelsMismatch PROPERTIES FIXTURES_REQUIRED "cli_case;cli_case_l3")
set_tests_properties(SpineRegApplications.CLI.RegisterXRayWrongView PROPERTIES DEPENDS SpineRegApplications.CLI.GeometryAP)

# Groupwise ultrasound registration (rigid initialisation, then per-vertebra BCLC2).
spinereg_cli_test(RegisterUSGroupwise ok ${_w}/gw/vertebra_22.tfm ${_sr} register-us --ct ${_w}/case/ct.nii.gz
  --us ${_w}/case/us.nii.gz --labels ${_w}/case/labels.nii.gz --beam-direction 0,-1,0 --mode groupwise --sigma 1
  --out ${_w}/gw --report ${_w}/gw_report.json)
spinereg_cli_test(RegisterUSGroupwiseNoLabels fail ${_w}/gw_bad/rigid.tfm ${_sr} register-us --ct ${_w}/case/ct.nii.gz
  --us ${_w}/case/us.nii.gz --beam-direction 0,-1,0 --mode groupwise --out ${_w}/gw_bad)
spinereg_cli_test(RegisterUSGroupwiseNegativeSigma fail ${_w}/gw_bad/rigid.tfm ${_sr} register-us --ct ${_w}/case/ct.nii.gz
  --us ${_w}/case/us.nii.gz --labels ${_w}/case/labels.nii.gz --beam-direction 0,-1,0 --mode groupwise --sigma -1
  --out ${_w}/gw_bad)
spinereg_cli_test(RegisterUSRigidWithSigma fail ${_w}/bad.tfm ${_sr} register-us --ct ${_w}/case/ct.nii.gz
  --us ${_w}/case/us.nii.gz --beam-direction 0,-1,0 --mode rigid --sigma 1 --out ${_w}/bad.tfm)
spinereg_cli_test(EvaluateGroupwiseMissingCase fail - ${_sr} evaluate groupwise --data ${_w}/no_such_case --trials 1)
# One start with the default levels (the rigid ones from the ultrasound spacing) and a token groupwise budget.
spinereg_cli_test(EvaluateGroupwiseOneStart ok ${_w}/eval_gw.json ${_sr} evaluate groupwise --data ${_w}/case
  --trials 1 --sigmas 0 --gw-evaluations 10 --threads 2 --json ${_w}/eval_gw.json)
spinereg_cli_test(EvaluateGroupwiseBadSigmas fail - ${_sr} evaluate groupwise --data ${_w}/case --trials 1
  --sigmas 0,-1)
# The thesis protocol (the case's CT vertebrae perturbed per start) on two vertebrae, and its options' errors.
spinereg_cli_test(EvaluateGroupwiseThesisOneStart ok ${_w}/gw_thesis_case/truth.json ${_sr} evaluate groupwise
  --data ${_w}/case --protocol thesis --levels L2-L3 --trials 1 --sigmas 1 --gw-evaluations 10 --threads 2
  --json ${_w}/eval_gw_thesis.json --write-perturbed ${_w}/gw_thesis_case)
spinereg_cli_test(EvaluateGroupwiseBadProtocol fail - ${_sr} evaluate groupwise --data ${_w}/case --trials 1
  --protocol natural)
spinereg_cli_test(EvaluateGroupwiseBadLevels fail - ${_sr} evaluate groupwise --data ${_w}/case --trials 1
  --levels L4-L2)
spinereg_cli_test(EvaluateGroupwiseBadRestPose fail - ${_sr} evaluate groupwise --data ${_w}/case --trials 1
  --rest-pose thesis)
spinereg_cli_test(EvaluateGroupwiseBadPerturbation fail - ${_sr} evaluate groupwise --data ${_w}/case --trials 1
  --protocol thesis --perturb-mm 40)
# Thesis-only options with the default protocol: an error, not silently ignored (no case written).
spinereg_cli_test(EvaluateGroupwiseThesisOptionWithoutThesis fail ${_w}/gw_wrong_protocol/truth.json ${_sr} evaluate
  groupwise --data ${_w}/case --trials 1 --write-perturbed ${_w}/gw_wrong_protocol)
spinereg_cli_test(EvaluateGroupwiseRestShapeWithoutThesis fail - ${_sr} evaluate groupwise --data ${_w}/case
  --trials 1 --rest-shape oracle)
spinereg_cli_test(EvaluateGroupwiseBadRestShape fail - ${_sr} evaluate groupwise --data ${_w}/case --trials 1
  --protocol thesis --rest-shape natural)
# The curvature-change protocol (the CT bent about the joints per start) on two vertebrae, and its errors.
spinereg_cli_test(EvaluateGroupwiseCurveChangeOneStart ok ${_w}/eval_gw_curve.json ${_sr} evaluate groupwise
  --data ${_w}/case --protocol thesis --curve-change 15 --levels L2-L3 --trials 1 --sigmas 1 --gw-evaluations 10
  --threads 2 --json ${_w}/eval_gw_curve.json)
spinereg_cli_test(EvaluateGroupwiseCurveChangeWithoutThesis fail - ${_sr} evaluate groupwise --data ${_w}/case
  --trials 1 --curve-change 15)
spinereg_cli_test(EvaluateGroupwiseBadCurveChange fail - ${_sr} evaluate groupwise --data ${_w}/case --trials 1
  --protocol thesis --curve-change 90)
spinereg_cli_test(EvaluateGroupwiseBadSoftTissue fail - ${_sr} evaluate groupwise --data ${_w}/case --trials 1
  --soft-tissue rigid)
spinereg_cli_test(EvaluateGroupwiseShellWithFixedTissue fail - ${_sr} evaluate groupwise --data ${_w}/case
  --trials 1 --soft-tissue fixed --tissue-shell-mm 2)
spinereg_cli_test(EvaluateGroupwiseBadMeasure fail - ${_sr} evaluate groupwise --data ${_w}/case --trials 1
  --gw-measure gradients)
spinereg_cli_test(EvaluateGroupwiseBadStep fail - ${_sr} evaluate groupwise --data ${_w}/case --trials 1
  --gw-step 0)
spinereg_cli_test(EvaluateGroupwiseBadRestarts fail - ${_sr} evaluate groupwise --data ${_w}/case --trials 1
  --gw-restarts 11)
spinereg_cli_test(EvaluateGroupwiseBadRuns fail - ${_sr} evaluate groupwise --data ${_w}/case --trials 1
  --gw-runs 0)
foreach(_t RegisterUSGroupwise RegisterUSGroupwiseNoLabels RegisterUSGroupwiseNegativeSigma RegisterUSRigidWithSigma
    EvaluateGroupwiseOneStart EvaluateGroupwiseBadSigmas EvaluateGroupwiseThesisOneStart EvaluateGroupwiseBadProtocol
    EvaluateGroupwiseBadLevels EvaluateGroupwiseBadRestPose EvaluateGroupwiseBadPerturbation
    EvaluateGroupwiseThesisOptionWithoutThesis EvaluateGroupwiseRestShapeWithoutThesis EvaluateGroupwiseBadRestShape
    EvaluateGroupwiseBadRestarts EvaluateGroupwiseBadRuns EvaluateGroupwiseCurveChangeOneStart
    EvaluateGroupwiseCurveChangeWithoutThesis EvaluateGroupwiseBadCurveChange EvaluateGroupwiseBadSoftTissue
    EvaluateGroupwiseShellWithFixedTissue EvaluateGroupwiseBadMeasure EvaluateGroupwiseBadStep)
  set_tests_properties(SpineRegApplications.CLI.${_t} PROPERTIES FIXTURES_REQUIRED cli_case)
endforeach()

# Gaussian route: register-gaussian fits the prior and caches it (--prior), a second run reads it,
# a file that is no prior is refused; evaluate gaussian with the VGR comparison.
spinereg_cli_test(RegisterGaussianFitsPrior ok ${_w}/gs_prior.radgs ${_sr} register-gaussian --ct ${_w}/case/ct.nii.gz
  --labels ${_w}/case/labels.nii.gz --level L3 --xray ${_w}/case/xray_ap.mha --view ${_w}/case/view_ap.json
  --xray ${_w}/case/xray_lat.mha --view ${_w}/case/view_lat.json --prior ${_w}/gs_prior.radgs --out ${_w}/gs.tfm
  --report ${_w}/gs_report.json)
spinereg_cli_test(RegisterGaussianReadsPrior ok ${_w}/gs2.tfm ${_sr} register-gaussian --ct ${_w}/case/ct.nii.gz
  --labels ${_w}/case/labels.nii.gz --level L3 --xray ${_w}/case/xray_ap.mha --view ${_w}/case/view_ap.json
  --xray ${_w}/case/xray_lat.mha --view ${_w}/case/view_lat.json --prior ${_w}/gs_prior.radgs --out ${_w}/gs2.tfm
  --reconstruction ${_w}/gs2_recon.nii.gz --threads 1)
# ... and one thread gives the very transform that all cores gave.
add_test(NAME SpineRegApplications.CLI.RegisterGaussianSameOnAnyThreads
  COMMAND ${CMAKE_COMMAND} -E compare_files ${_w}/gs.tfm ${_w}/gs2.tfm)
set_tests_properties(SpineRegApplications.CLI.RegisterGaussianSameOnAnyThreads PROPERTIES LABELS "cli"
  DEPENDS "SpineRegApplications.CLI.RegisterGaussianFitsPrior;SpineRegApplications.CLI.RegisterGaussianReadsPrior")
spinereg_cli_test(RegisterGaussianBadPrior fail ${_w}/gs_bad.tfm ${_sr} register-gaussian --ct ${_w}/case/ct.nii.gz
  --labels ${_w}/case/labels.nii.gz --level L3 --xray ${_w}/case/xray_ap.mha --view ${_w}/case/view_ap.json
  --xray ${_w}/case/xray_lat.mha --view ${_w}/case/view_lat.json --prior ${_w}/not_an_image.nii.gz --out ${_w}/gs_bad.tfm)
spinereg_cli_test(EvaluateGaussianCompareVGR ok ${_w}/eval_gs.md ${_sr} evaluate gaussian --data ${_w}/case --level L3
  --trials 1 --prior ${_w}/gs_prior.radgs --compare-vgr --out ${_w}/eval_gs.md --json ${_w}/eval_gs.json)
foreach(_t RegisterGaussianFitsPrior RegisterGaussianReadsPrior RegisterGaussianBadPrior EvaluateGaussianCompareVGR)
  set_tests_properties(SpineRegApplications.CLI.${_t} PROPERTIES FIXTURES_REQUIRED cli_case)
endforeach()
set_tests_properties(SpineRegApplications.CLI.RegisterGaussianReadsPrior SpineRegApplications.CLI.EvaluateGaussianCompareVGR
  PROPERTIES DEPENDS SpineRegApplications.CLI.RegisterGaussianFitsPrior)

# The --report JSON of every register command: the contract's keys and a
# consistent convergence history (python3's json module; Debian's python3 is a
# dependency).
if(EXISTS /usr/bin/python3)
  add_test(NAME SpineRegApplications.CLI.ReportContents
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/spinereg_report_check.py
      ${_w}/vgc.json ${_w}/cmaes.json ${_w}/us_report.json ${_w}/gw_report.json ${_w}/gs_report.json)
  set_tests_properties(SpineRegApplications.CLI.ReportContents PROPERTIES LABELS "cli" FIXTURES_REQUIRED cli_reports)
  foreach(_t RegisterXRayVGC RegisterXRayCMAES RegisterUSRigid RegisterUSGroupwise RegisterGaussianFitsPrior)
    set_tests_properties(SpineRegApplications.CLI.${_t} PROPERTIES FIXTURES_SETUP cli_reports)
  endforeach()
endif()

# spinereg drr streams an uncompressed MetaImage CT and reads others whole: the same DRRs.
if(EXISTS /usr/bin/python3)
  add_test(NAME SpineRegApplications.CLI.DRRStreamedCTEqualsWholeCT
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/spinereg_drr_stream_check.py ${_sr} ${_w}/case ${_w}/drr_stream)
  set_tests_properties(SpineRegApplications.CLI.DRRStreamedCTEqualsWholeCT PROPERTIES LABELS "cli"
    FIXTURES_REQUIRED cli_case)
endif()

# The bad-input suite: malformed views, transforms, label maps, images,
# truncated files and unusable folders, each one error line naming the problem,
# a non-zero exit and no output (it prints how many cases it ran).
if(EXISTS /usr/bin/python3)
  add_test(NAME SpineRegApplications.CLI.BadInputSuite
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/spinereg_bad_input_suite.py ${_sr} ${_w}/case ${_w}/bad_inputs)
  set_tests_properties(SpineRegApplications.CLI.BadInputSuite PROPERTIES LABELS "cli" FIXTURES_REQUIRED cli_case)
endif()
spinereg_cli_test(ConvertCT ok ${_w}/ct_converted.mha ${_sr} convert --in ${_w}/case/ct.nii.gz --out ${_w}/ct_converted.mha)
set_tests_properties(SpineRegApplications.CLI.ConvertCT PROPERTIES FIXTURES_REQUIRED cli_case)

# The protocol options every evaluate mode shares (parsed before the case is read).
spinereg_cli_test(EvaluateNegativeRange fail - ${_sr} evaluate xray --data ${_w}/case --range-mm -1)
spinereg_cli_test(EvaluateGroupwiseNaNRange fail - ${_sr} evaluate groupwise --data ${_w}/case --range-deg nan)
spinereg_cli_test(EvaluateUSZeroTrials fail - ${_sr} evaluate us --data ${_w}/case --trials 0)
# On the real case, so that the failure is the option's, not a missing case.
foreach(_t EvaluateNegativeRange EvaluateGroupwiseNaNRange EvaluateUSZeroTrials)
  set_tests_properties(SpineRegApplications.CLI.${_t} PROPERTIES FIXTURES_REQUIRED cli_case)
endforeach()

# docs/cli.md carries the --help texts: it must match the binary (Utilities/cli-doc.sh regenerates it).
add_test(NAME SpineReg.Docs.CLIReferenceIsCurrent
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/../../../Utilities/cli-doc.sh $<TARGET_FILE:spinereg>
          ${CMAKE_CURRENT_SOURCE_DIR}/../../../docs/cli.md --check)
set_tests_properties(SpineReg.Docs.CLIReferenceIsCurrent PROPERTIES LABELS "cli;docs")
