# One test executable per module area; Catch2 2.x from Debian.
add_library(flume_test_main OBJECT main.cpp)
target_link_libraries(flume_test_main PUBLIC Catch2::Catch2)

function(flume_test name)
  add_executable(${name} ${ARGN} $<TARGET_OBJECTS:flume_test_main>)
  target_link_libraries(${name} PRIVATE flume_tools Catch2::Catch2)
  target_compile_definitions(${name} PRIVATE FLUME_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME ${name} COMMAND ${name})
endfunction()

flume_test(test_contact test_contact.cpp)
flume_test(test_incline test_incline.cpp)
flume_test(test_energy test_energy.cpp)
flume_test(test_walls test_walls.cpp)
flume_test(test_run test_run.cpp)
include(scene_tests.cmake)

# The EX set-up against the independent LIGGGHTS runs EX and EX2 of ../shared/lab-examples:
# 3 packing seeds, about 5 minutes each on 2 cores (tools/validate_ex; criteria in validate_ex.py).
add_test(NAME validation_ex
         COMMAND sh -c "rm -rf ${CMAKE_CURRENT_BINARY_DIR}/validate-ex && FLUME=$<TARGET_FILE:flume> CHECK=1 ${PROJECT_SOURCE_DIR}/tools/validate_ex 3 ${CMAKE_CURRENT_BINARY_DIR}/validate-ex"
         WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(validation_ex PROPERTIES LABELS validation TIMEOUT 3600)
# Issue 4's check: EX imported and replayed with its own reference-run.toml, 3 packings, must have
# an arrival error RMS of at most 5 % (tools/validate_replay; about 15 minutes on 2 cores).
add_test(NAME validation_replay_ex
         COMMAND sh -c "rm -rf ${CMAKE_CURRENT_BINARY_DIR}/replay-ex && FLUME=$<TARGET_FILE:flume> ${PROJECT_SOURCE_DIR}/tools/validate_replay EX 3 ${CMAKE_CURRENT_BINARY_DIR}/replay-ex"
         WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(validation_replay_ex PROPERTIES LABELS validation TIMEOUT 3600)
flume_test(test_photo_cell test_photo_cell.cpp)
flume_test(test_instruments test_instruments.cpp)
flume_test(test_replay test_replay.cpp)
flume_test(test_camera test_camera.cpp)
flume_test(test_import test_import.cpp)
set_tests_properties(test_import PROPERTIES LABELS import)
include(import_tests.cmake)
