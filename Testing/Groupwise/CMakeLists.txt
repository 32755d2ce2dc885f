# Groupwise (per-vertebra) ultrasound registration on the phantom: the
# integration test, and spinereg_gw_scan (1D scans of the groupwise measure
# through a case's truth). The evaluation cases (per-vertebra perturbations,
# curvature change between CT and ultrasound) come from `spinereg phantom`.
if(NOT TARGET SpineRegGroupwise OR NOT TARGET SpineRegPhantom OR NOT TARGET SpineRegEvaluation)
  return()
endif()
if(BUILD_TESTING)
  add_executable(SpineRegGroupwiseIntegrationGTest itkGroupwisePhantomGTest.cxx)
  target_link_libraries(SpineRegGroupwiseIntegrationGTest PRIVATE
    SpineRegGroupwise SpineRegPhantom SpineRegEvaluation GTest::gtest GTest::gtest_main)
  gtest_discover_tests(SpineRegGroupwiseIntegrationGTest TEST_PREFIX "SpineRegGroupwise.Integration."
    DISCOVERY_MODE PRE_TEST PROPERTIES LABELS "integration" DISCOVERY_TIMEOUT 60)
endif()
add_executable(spinereg_gw_scan spinereg_gw_scan.cxx)
target_link_libraries(spinereg_gw_scan PRIVATE SpineRegGroupwise SpineRegEvaluation)
# spinereg_gw_bench: ms per groupwise evaluation, whole and with one varying block, and their ratio.
add_executable(spinereg_gw_bench spinereg_gw_bench.cxx)
target_link_libraries(spinereg_gw_bench PRIVATE SpineRegGroupwise SpineRegEvaluation)
