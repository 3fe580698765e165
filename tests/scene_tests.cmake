# Scene validation: the parser and compile_model (test_scene), and the `flume` command's answers
# to good and bad scenes (cli_*). Included from tests/CMakeLists.txt. All are labelled `scene`
# (and the command's `cli`): `ctest -L scene` runs them alone, in about a second.
flume_test(test_scene test_scene.cpp)
set_tests_properties(test_scene PROPERTIES LABELS scene)

# flume_cli_test(NAME EXIT PATTERN ARGS...): runs `flume ARGS...` and passes when it exits with
# EXIT ("nonzero": any failure) and its output (stdout and stderr) matches the extended regular
# expression PATTERN. Both are checked by the shell: CTest's PASS_REGULAR_EXPRESSION alone would
# ignore the exit code.
set(FLUME_CLI_EXPECT [=[
want=$1; pattern=$2; shift 2
out=$("$@" 2>&1); rc=$?
printf '%s\n' "$out"
echo "[exit code $rc, expected $want]"
case $want in
  nonzero) [ "$rc" -ne 0 ] ;;
  *) [ "$rc" -eq "$want" ] ;;
esac || { echo "FAIL: wrong exit code"; exit 1; }
printf '%s\n' "$out" | grep -E -q -- "$pattern" || { echo "FAIL: the output does not match: $pattern"; exit 1; }
]=])
function(flume_cli_test name want pattern)
  add_test(NAME ${name}
           COMMAND sh -c "${FLUME_CLI_EXPECT}" cli_expect ${want} "${pattern}" $<TARGET_FILE:flume> ${ARGN}
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(${name} PROPERTIES LABELS "scene;cli")
endfunction()

set(FIXTURES ${CMAKE_CURRENT_SOURCE_DIR}/fixtures)

# Invalid scenes exit 2 (tools/runner.hpp: kBadInput) and name the key and the reason.
flume_cli_test(cli_check_unknown_key 2 "invalid scene: .*bad_key\\.toml: 'flume\\.wall_hieght_m': unknown key"
               check ${FIXTURES}/bad_key.toml)
flume_cli_test(cli_check_narrow_slit 2 "'baffle_row\\[0\\]\\.baffles_y_m': a slit of 5\\.0+ mm is narrower than the largest grain"
               check ${FIXTURES}/bad_slit.toml)
flume_cli_test(cli_check_dt_too_large 2 "'time\\.dt_s': the step .* is above the explicit stability limit"
               check ${FIXTURES}/bad_dt.toml)
flume_cli_test(cli_check_not_toml 2 "not_toml\\.toml: not valid TOML at line 5"
               check ${FIXTURES}/not_toml.toml)
flume_cli_test(cli_check_missing_file 2 "no-such-scene\\.toml: cannot open the file"
               check ${CMAKE_CURRENT_BINARY_DIR}/no-such-scene.toml)
# `run` refuses a missing scene file before it starts (and writes nothing).
flume_cli_test(cli_run_missing_file 2 "no-such-scene\\.toml: cannot open the file"
               run ${CMAKE_CURRENT_BINARY_DIR}/no-such-scene.toml -o ${CMAKE_CURRENT_BINARY_DIR}/cli-missing.h5)

# Valid scenes and help exit 0.
flume_cli_test(cli_check_fixture 0 "valid.toml: valid" check ${FIXTURES}/valid.toml)
flume_cli_test(cli_check_ex 0 "ex\\.toml: valid" check ${PROJECT_SOURCE_DIR}/data/scenes/ex.toml)
flume_cli_test(cli_check_default_scene 0 "default scene.*: valid" check)
flume_cli_test(cli_help 0 "Exit codes: 0 ok" --help)
flume_cli_test(cli_no_subcommand 1 "subcommand")
