# The `flume` command's answers to a bad command line (exit 1, naming the option and why) and to an
# output it must not write over (exit 4, before any work), with flume_cli_test from
# scene_tests.cmake. All are labelled `cli` and take well under a second each.
set(CLI_SCENE ${FIXTURES}/valid.toml)
set(CLI_OUT ${CMAKE_CURRENT_BINARY_DIR}/cli-refused.h5)
flume_cli_test(cli_unknown_subcommand 1 "'frobnicate' is not a subcommand" frobnicate)
flume_cli_test(cli_unknown_bench 1 "'frob' is not a subcommand" bench frob)
flume_cli_test(cli_run_no_threads 1 "--threads: Value 0 not in range 1 to 1024" run ${CLI_SCENE} -o ${CLI_OUT} -t 0)
flume_cli_test(cli_run_negative_seed 1 "--seed: '-5' is not a whole number" run ${CLI_SCENE} -o ${CLI_OUT} --seed -5)
flume_cli_test(cli_run_overlong_seed 1 "--seed: '18446744073709551616' is not a whole number"
               run ${CLI_SCENE} -o ${CLI_OUT} --seed 18446744073709551616)
flume_cli_test(cli_bench_no_repeats 1 "--repeats: Value 0 not in range" bench dem -n 200 -s 10 -r 0 --no-liggghts)
flume_cli_test(cli_bench_no_grains 1 "--particles: Value 0 not in range" bench dem -n 0 -s 10 --no-liggghts)
flume_cli_test(cli_bench_import_nan 1 "--minutes: 'nan' is outside" bench import -m nan)
# A folder, or a device such as /dev/null, would be replaced by (or refuse) the finished run's
# rename only after the whole run.
flume_cli_test(cli_run_into_folder 4 "exists and is not a regular file" run ${CLI_SCENE} -o ${CMAKE_CURRENT_BINARY_DIR})
flume_cli_test(cli_run_into_device 4 "/dev/null: exists and is not a regular file" run ${CLI_SCENE} -o /dev/null)
# (CMake drops an empty argument, so the shell passes it.)
add_test(NAME cli_run_empty_output
         COMMAND sh -c [=[out=$("$1" run "$2" -o '' 2>&1); rc=$?; printf '%s\n' "$out"
[ $rc -eq 4 ] && printf '%s\n' "$out" | grep -q "the output file's name is empty"]=] cli_empty $<TARGET_FILE:flume> ${CLI_SCENE})
set_tests_properties(cli_run_empty_output PROPERTIES LABELS cli)
# `check` says "valid" only once the instruments are checked too.
add_test(NAME cli_check_bad_instruments_not_valid
         COMMAND sh -c [=[out=$("$1" check "$2" 2>&1); rc=$?; printf '%s\n' "$out"
[ $rc -eq 2 ] || { echo "FAIL: exit $rc, expected 2"; exit 1; }
printf '%s\n' "$out" | grep -q "'sensor\[1\]\.id': \"P1\" is declared twice" || { echo "FAIL: no reason given"; exit 1; }
! printf '%s\n' "$out" | grep -q ': valid$' || { echo "FAIL: called valid first"; exit 1; }]=]
         cli_check $<TARGET_FILE:flume> ${FIXTURES}/bad_sensor_twice.toml)
set_tests_properties(cli_check_bad_instruments_not_valid PROPERTIES LABELS "scene;cli")
