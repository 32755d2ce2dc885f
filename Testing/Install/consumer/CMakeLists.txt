# A program of a SpineReg user, built against the installed package only:
# find_package(SpineReg) and its libraries (the test check_install.sh builds it).
cmake_minimum_required(VERSION 3.16)
project(SpineRegConsumer C CXX) # C too: ITK's config looks for HDF5 with a C test
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(SpineReg REQUIRED)
add_executable(consumer consumer.cxx)
target_link_libraries(consumer SpineRegEvaluation SpineRegPhantom SpineRegProjection SpineRegRadiativeGaussians
  SpineRegUltrasound SpineRegVolumeGradient)
