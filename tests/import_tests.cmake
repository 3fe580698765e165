# The `flume import` and `flume inspect` commands' answers (exit codes of tools/runner.hpp and
# their messages), with flume_cli_test of scene_tests.cmake. Labelled `import` and `cli`.
set(LAB_EX ${PROJECT_SOURCE_DIR}/../shared/lab-examples/EX)

flume_cli_test(cli_import_ex 0 "imported test \"EX\" .* 12 instruments, 26000 samples each"
               import ${LAB_EX} -o ${CMAKE_CURRENT_BINARY_DIR}/cli-ex.h5)
flume_cli_test(cli_import_inspect_ex 0 "P01 +-> P02 +0\\.500 m" inspect ${CMAKE_CURRENT_BINARY_DIR}/cli-ex.h5)
flume_cli_test(cli_import_inspect_json 0 "\"warnings_count\": 0" inspect ${CMAKE_CURRENT_BINARY_DIR}/cli-ex.h5 --json)
set_tests_properties(cli_import_ex PROPERTIES FIXTURES_SETUP cli_ex_test)
set_tests_properties(cli_import_inspect_ex cli_import_inspect_json PROPERTIES FIXTURES_REQUIRED cli_ex_test)
flume_cli_test(cli_import_help 0 "^Fatal \\(exit 2, one message, no output file written\\)" import --help)
flume_cli_test(cli_import_missing_folder 2 "no-such-export: no such folder"
               import ${CMAKE_CURRENT_BINARY_DIR}/no-such-export -o ${CMAKE_CURRENT_BINARY_DIR}/cli-none.h5)
flume_cli_test(cli_import_unwritable 4 "cannot create the HDF5 file"
               import ${LAB_EX} -o ${CMAKE_CURRENT_BINARY_DIR}/no-such-folder/ex.h5)
flume_cli_test(cli_import_inspect_not_a_test 4 "cannot open as an HDF5 file" inspect ${LAB_EX}/test.toml)

# A fatal fault (an unknown sensor kind) exits 2 with the place named, and leaves no file behind.
set(FLUME_IMPORT_WRITES_NOTHING [=[
flume=$1; ex=$2
rm -rf sonar sonar.h5 && mkdir sonar || exit 1
sed 's/kind = "laser"/kind = "sonar"/' "$ex/test.toml" > sonar/test.toml
head -n 50 "$ex/logger.csv" > sonar/logger.csv
out=$("$flume" import sonar -o sonar.h5 2>&1); rc=$?
printf '%s\n' "$out"
[ "$rc" -eq 2 ] || { echo "FAIL: exit code $rc, expected 2"; exit 1; }
printf '%s\n' "$out" | grep -q "sonar/test.toml:[0-9]*:8: 'sensor\[10\]\.kind': unknown sensor kind" || { echo "FAIL: the message"; exit 1; }
[ ! -e sonar.h5 ] && [ ! -e sonar.h5.partial ] || { echo "FAIL: an output file was left behind"; exit 1; }
]=])
add_test(NAME cli_import_fatal_writes_nothing
         COMMAND sh -c "${FLUME_IMPORT_WRITES_NOTHING}" import_expect $<TARGET_FILE:flume> ${LAB_EX}
         WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(cli_import_ex cli_import_inspect_ex cli_import_inspect_json cli_import_help cli_import_missing_folder
                     cli_import_unwritable cli_import_inspect_not_a_test cli_import_fatal_writes_nothing
                     PROPERTIES LABELS "import;cli")
