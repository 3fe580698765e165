cmake_minimum_required(VERSION 3.25)
# C is enabled because Debian's FindHDF5 needs it.
project(flume_twin LANGUAGES C CXX VERSION 0.1)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# No -ffast-math: runs must be bit-reproducible and NaN checks must work. -fno-math-errno only
# lets sqrt be the instruction alone (no errno is read anywhere); results are the same bits.
# The instruction set: x86-64-v3 (AVX2) where the machine that builds can run it, which lets the
# pass take four contacts at a time (sim/lanes.hpp), else x86-64-v2. Both give the same bits: the
# lanes make the scalar code's IEEE operations, and contraction into FMA is off (below).
# FLUME_MARCH overrides the choice.
include(CheckCSourceRuns)
set(CMAKE_REQUIRED_FLAGS "-march=x86-64-v3")
check_c_source_runs("int main(void) { __builtin_cpu_init(); return !__builtin_cpu_supports(\"x86-64-v3\"); }"
                    FLUME_BUILD_HOST_RUNS_X86_64_V3)
unset(CMAKE_REQUIRED_FLAGS)
if(FLUME_BUILD_HOST_RUNS_X86_64_V3)
  set(FLUME_MARCH_DEFAULT x86-64-v3)
else()
  set(FLUME_MARCH_DEFAULT x86-64-v2)
endif()
set(FLUME_MARCH ${FLUME_MARCH_DEFAULT} CACHE STRING "the -march the build targets (x86-64-v3 or x86-64-v2)")
message(STATUS "flume-twin: -march=${FLUME_MARCH}")
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -march=${FLUME_MARCH} -fno-math-errno -DNDEBUG")

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(spdlog REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Catch2 2 REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio video calib3d)
find_package(PNG REQUIRED)
# libdeflate compresses the HDF5 chunks (data/h5.cpp); Debian ships no CMake config for it.
find_path(LIBDEFLATE_INCLUDE_DIR libdeflate.h REQUIRED)
find_library(LIBDEFLATE_LIBRARY deflate REQUIRED)

# Aggregates are initialised in part on purpose (the rest keep their defaults). No fused
# multiply-adds by contraction: what a pair's j computes is the exact negative of what its i
# computes only if a*b + c*d is rounded the same both ways (sim/state.hpp, ContactList).
add_compile_options(-Wall -Wextra -Wno-unused-parameter -Wno-missing-field-initializers -ffp-contract=off)

# sim/: scene -> model -> state, step(). Knows no file format beyond the scene TOML.
set(FLUME_SIM_SOURCES sim/scene.cpp sim/contact_law.cpp sim/model.cpp sim/state.cpp sim/neighbors.cpp
  sim/step.cpp sim/team.cpp sim/fill.cpp sim/diagnostics.cpp)
add_library(flume_sim ${FLUME_SIM_SOURCES})
# The same for x86-64-v2 where the build targets v3, for the tests only (tests/heap_bits.cpp): the
# pass's paths without AVX run nowhere else on such a machine, and must give v3's bits.
if(FLUME_MARCH STREQUAL "x86-64-v3")
  add_library(flume_sim_v2 ${FLUME_SIM_SOURCES})
  target_compile_options(flume_sim_v2 PUBLIC -march=x86-64-v2)  # after the build type's -march, so it wins
endif()
foreach(sim flume_sim flume_sim_v2)
  if(TARGET ${sim})
    target_include_directories(${sim} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
    target_link_libraries(${sim} PUBLIC Eigen3::Eigen tomlplusplus::tomlplusplus spdlog::spdlog OpenMP::OpenMP_CXX)
  endif()
endforeach()

# sensors/: instruments and their ground truth; they read a State and never change it.
add_library(flume_sensors sensors/photo_cell.cpp sensors/declarations.cpp sensors/recorder.cpp sensors/arrival.cpp
  sensors/camera.cpp sensors/camera_sampler.cpp)
# sqrt without errno (results unchanged, NaN kept): lets the camera's per-grain loop vectorise.
set_source_files_properties(sensors/camera.cpp PROPERTIES COMPILE_OPTIONS -fno-math-errno)
target_link_libraries(flume_sensors PUBLIC flume_sim ${OpenCV_LIBS})

# data/: HDF5 run and test files, XDMF sidecars, checkpoints, the lab export's import, replays.
add_library(flume_data data/h5.cpp data/run_file.cpp data/checkpoint.cpp data/lab_test.cpp data/instrument_io.cpp
  data/test_file.cpp data/lab_import.cpp data/replay_scene.cpp data/compare.cpp data/frames.cpp)
target_include_directories(flume_data PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${HDF5_INCLUDE_DIRS} ${LIBDEFLATE_INCLUDE_DIR})
target_link_libraries(flume_data PUBLIC flume_sim flume_sensors ${HDF5_C_LIBRARIES} PNG::PNG ${LIBDEFLATE_LIBRARY})

# tools/: the `flume` command and the run driver. The demo scene is compiled in as the default,
# and the EX scene as the lab-size run of `flume bench render`.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/data/scenes/demo.toml DEMO_SCENE)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/data/scenes/ex.toml EX_SCENE)
configure_file(tools/default_scene.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/default_scene.cpp @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS data/scenes/demo.toml data/scenes/ex.toml)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/tools/liggghts/bench_bed.in.template LIGGGHTS_TEMPLATE)
configure_file(tools/liggghts_template.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/liggghts_template.cpp @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS tools/liggghts/bench_bed.in.template)
add_library(flume_tools tools/runner.cpp tools/bench_dem.cpp tools/bench_render.cpp tools/bench_import.cpp
  tools/inspect.cpp tools/replay.cpp tools/svg_plot.cpp tools/render.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/default_scene.cpp ${CMAKE_CURRENT_BINARY_DIR}/liggghts_template.cpp)
target_include_directories(flume_tools PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(flume_tools PUBLIC flume_data CLI11::CLI11)
target_compile_definitions(flume_tools PRIVATE FLUME_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")

add_executable(flume tools/flume.cpp)
target_link_libraries(flume PRIVATE flume_tools)

enable_testing()
add_subdirectory(tests)
