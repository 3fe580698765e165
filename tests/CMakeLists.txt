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
flume_test(test_team test_team.cpp)
# The same with OpenMP's threads bound, one to each CPU: the team's workers must be bound as they are.
add_test(NAME test_team_bound COMMAND test_team "each worker runs where OpenMP puts the thread of its number")
set_tests_properties(test_team_bound PROPERTIES ENVIRONMENT "OMP_PROC_BIND=true;OMP_PLACES=threads")
include(scene_tests.cmake)
include(cli_tests.cmake)
# The heap's bits on 1, 2 and 3 threads, split evenly or at odd grains, streamed or not, must be
# one; and the same for x86-64-v2 where the build targets v3 (heap_bits.cpp).
add_executable(heap_bits heap_bits.cpp)
target_link_libraries(heap_bits PRIVATE flume_sim)
if(TARGET flume_sim_v2)
  add_executable(heap_bits_v2 heap_bits.cpp)
  target_link_libraries(heap_bits_v2 PRIVATE flume_sim_v2)  # its -march too, for every inline function
  set(FLUME_SAME_BITS [=[
v3=$("$1"); rc3=$?; v2=$("$2"); rc2=$?
printf 'x86-64-v3:\n%s\nx86-64-v2:\n%s\n' "$v3" "$v2"
[ $rc3 -eq 0 ] && [ $rc2 -eq 0 ] || { echo "FAIL: a build's runs do not give one hash"; exit 1; }
[ "$v3" = "$v2" ] || { echo "FAIL: x86-64-v2 gives other bits than x86-64-v3"; exit 1; }
]=])
  add_test(NAME heap_bits COMMAND sh -c "${FLUME_SAME_BITS}" heap_bits $<TARGET_FILE:heap_bits> $<TARGET_FILE:heap_bits_v2>)
else()
  add_test(NAME heap_bits COMMAND heap_bits)
endif()

# The EX set-up against the independent LIGGGHTS runs EX and EX2 of ../shared/lab-examples
# (tools/validate_ex; criteria in validate_ex.py): 10 packing seeds, about 1.5 minutes each on 2
# cores. Where the front comes thin (P07-P09) one seed's arrival varies by about 6 % of the
# travel time, so the mean of 3 seeds moves by some 3.5 %, and the check's 8 % per cell judged a
# realization more than the model: of the same code, seeds 1-3 put P09 at 6.4 % and seeds 4-6 at
# 8.4 %. Ten seeds hold the mean to about 2 % (BENCHMARKS.md, session 27).
add_test(NAME validation_ex
         COMMAND sh -c "rm -rf ${CMAKE_CURRENT_BINARY_DIR}/validate-ex && FLUME=$<TARGET_FILE:flume> CHECK=1 ${PROJECT_SOURCE_DIR}/tools/validate_ex 10 ${CMAKE_CURRENT_BINARY_DIR}/validate-ex"
         WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(validation_ex PROPERTIES LABELS validation TIMEOUT 3600)
# Issue 4's check: EX imported and replayed with its own reference-run.toml, 3 packings, must have
# an arrival error RMS of at most 5 % (tools/validate_replay; about 15 minutes on 2 cores).
add_test(NAME validation_replay_ex
         COMMAND sh -c "rm -rf ${CMAKE_CURRENT_BINARY_DIR}/replay-ex && FLUME=$<TARGET_FILE:flume> ${PROJECT_SOURCE_DIR}/tools/validate_replay EX 3 ${CMAKE_CURRENT_BINARY_DIR}/replay-ex"
         WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(validation_replay_ex PROPERTIES LABELS validation TIMEOUT 3600)
# `flume bench dem --bed`: a bed that one run settles and saves, the next reads and steps to the
# same final state, to the bit; a bed of another size, or in a folder that is not there, is
# refused, naming the file (exit 4).
set(FLUME_SAVED_BED [=[
flume=$1; bed=$2; rm -f "$bed"
final_state() { "$flume" bench dem -n $1 -s 50 -r 1 --no-liggghts --json --bed "$bed" | sed -n 's/.*"state_hash": "\([0-9a-f]*\)".*/\1/p'; }
settled=$(final_state 200); [ -f "$bed" ] || { echo "FAIL: no bed saved at $bed"; exit 1; }
read=$(final_state 200); echo "settled $settled, read $read"
[ -n "$settled" ] && [ "$settled" = "$read" ] || { echo "FAIL: the saved bed steps to another state"; exit 1; }
out=$("$flume" bench dem -n 300 -s 50 -r 1 --no-liggghts --bed "$bed" 2>&1); rc=$?; echo "$out"
[ "$rc" -eq 4 ] || { echo "FAIL: exit $rc for a bed of another size, expected 4"; exit 1; }
echo "$out" | grep -q "$bed: .*another scene.*a bed of 300 grains" || { echo "FAIL: the message does not say why"; exit 1; }
out=$("$flume" bench dem -n 200 --no-liggghts --bed "$bed.none/bed.h5" 2>&1); rc=$?; echo "$out"
[ "$rc" -eq 4 ] && echo "$out" | grep -q "$bed.none/bed.h5: cannot save the bed there: .* is not a folder" ||
  { echo "FAIL: a bed in a folder that is not there must be refused before settling (exit $rc)"; exit 1; }
]=])
add_test(NAME cli_bench_saved_bed
         COMMAND sh -c "${FLUME_SAVED_BED}" saved_bed $<TARGET_FILE:flume> ${CMAKE_CURRENT_BINARY_DIR}/saved-bed.h5)
set_tests_properties(cli_bench_saved_bed PROPERTIES LABELS cli)
flume_test(test_photo_cell test_photo_cell.cpp)
flume_test(test_instruments test_instruments.cpp)
flume_test(test_replay test_replay.cpp)
flume_test(test_camera test_camera.cpp)
flume_test(test_import test_import.cpp)
set_tests_properties(test_import PROPERTIES LABELS import)
include(import_tests.cmake)
