find_package(GTest REQUIRED CONFIG)
include(GoogleTest)

# Debian's interpreter, where python3-scipy, python3-cvxopt and python3-grpcio live (another
# python3 may come first on PATH).
find_program(ALICEBENCH_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT ALICEBENCH_PYTHON)
  find_program(ALICEBENCH_PYTHON NAMES python3 REQUIRED)
endif()

# The tests of the concurrent parts (store, job manager, executor, service end to end), labelled
# `concurrent`: CI builds target concurrent_tests in the tsan preset and runs them under
# ThreadSanitizer (deploy/test.sh, ctest preset tsan-concurrent).
set(ALICEBENCH_CONCURRENT_TESTS store_test service_parts_test service_e2e_test)
add_custom_target(concurrent_tests)
add_dependencies(concurrent_tests ${ALICEBENCH_CONCURRENT_TESTS})

# ab_gtest(name src...): one gtest binary, its cases registered with CTest.
function(ab_gtest name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE alicebench_engine GTest::gtest_main GTest::gmock)
  target_compile_options(${name} PRIVATE ${ALICEBENCH_WARNINGS})
  target_compile_definitions(${name} PRIVATE
    ALICEBENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}" ALICEBENCH_PYTHON="${ALICEBENCH_PYTHON}")
  set(labels "")
  if(name IN_LIST ALICEBENCH_CONCURRENT_TESTS)
    set(labels LABELS concurrent)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 ${labels})
endfunction()

# One line per test binary (kept one per line so parallel work edits distinct lines).
ab_gtest(trial_test worker/model/trial_test.cc)
ab_gtest(riccati_test worker/solvers/riccati_test.cc)
ab_gtest(engine_test worker/runner/engine_test.cc)
ab_gtest(rng_test worker/model/rng_test.cc)
ab_gtest(numpy_random_test worker/model/numpy_random_test.cc)
target_link_libraries(riccati_test PRIVATE nlohmann_json::nlohmann_json)
ab_gtest(stats_test worker/stats/stats_test.cc)
target_link_libraries(stats_test PRIVATE nlohmann_json::nlohmann_json)
ab_gtest(shift_test worker/stats/shift_test.cc)
target_link_libraries(shift_test PRIVATE nlohmann_json::nlohmann_json)
ab_gtest(changepoint_test worker/regress/changepoint_test.cc)
target_link_libraries(changepoint_test PRIVATE nlohmann_json::nlohmann_json)
ab_gtest(speed_test worker/regress/speed_test.cc)
target_link_libraries(speed_test PRIVATE nlohmann_json::nlohmann_json)
ab_gtest(paired_stats_test worker/stats/paired_stats_test.cc)
target_link_libraries(paired_stats_test PRIVATE nlohmann_json::nlohmann_json)
ab_gtest(regress_verdict_test worker/regress/regress_verdict_test.cc)
ab_gtest(curves_test worker/analysis/curves_test.cc)
ab_gtest(report_test client/report_test.cc)
ab_gtest(algorithm_select_test client/algorithm_select_test.cc)
target_link_libraries(algorithm_select_test PRIVATE alicebench_cli)
ab_gtest(figure_many_test client/figure_many_test.cc)
ab_gtest(regress_slot_test client/regress_slot_test.cc)
target_link_libraries(regress_slot_test PRIVATE alicebench_cli)
target_link_libraries(figure_many_test PRIVATE alicebench_cli)
target_link_libraries(report_test PRIVATE alicebench_run nlohmann_json::nlohmann_json)
ab_gtest(regress_report_test client/regress_report_test.cc)
target_link_libraries(regress_report_test PRIVATE alicebench_cli)
ab_gtest(regress_cli_test client/regress_cli_test.cc)
target_link_libraries(regress_cli_test PRIVATE alicebench_cli alicebench_service
                      nlohmann_json::nlohmann_json)
target_compile_definitions(regress_cli_test PRIVATE ALICEBENCH_CLI_BIN="$<TARGET_FILE:alicebench>")
add_dependencies(regress_cli_test alicebench)
ab_gtest(spec_io_test worker/model/spec_io_test.cc)
ab_gtest(validate_test worker/model/validate_test.cc)
ab_gtest(sweep_test worker/model/sweep_test.cc)
ab_gtest(quote_test worker/model/quote_test.cc)
ab_gtest(hostile_spec_test e2e/hostile_spec_test.cc)
target_link_libraries(hostile_spec_test PRIVATE alicebench_cli alicebench_service)
ab_gtest(alice_solver_test worker/solvers/alice_solver_test.cc)
ab_gtest(alice_trials_certified_test worker/controllers/alice_trials_certified_test.cc)
target_link_libraries(alice_solver_test PRIVATE nlohmann_json::nlohmann_json)
ab_gtest(trial_codec_test server/trial_codec_test.cc)
target_link_libraries(trial_codec_test PRIVATE alicebench_service)
ab_gtest(store_test server/store_test.cc)
target_link_libraries(store_test PRIVATE alicebench_service SQLite::SQLite3)
ab_gtest(service_e2e_test e2e/service_e2e_test.cc)
ab_gtest(sweep_service_test e2e/sweep_service_test.cc)
target_link_libraries(sweep_service_test PRIVATE alicebench_cli alicebench_service)
target_link_libraries(service_e2e_test PRIVATE alicebench_cli alicebench_service)
ab_gtest(regress_store_test server/regress_store_test.cc)
target_link_libraries(regress_store_test PRIVATE alicebench_service SQLite::SQLite3)
ab_gtest(retention_store_test server/retention_store_test.cc)
target_link_libraries(retention_store_test PRIVATE alicebench_service SQLite::SQLite3)
ab_gtest(regress_service_test e2e/regress_service_test.cc)
target_link_libraries(regress_service_test PRIVATE alicebench_cli alicebench_service SQLite::SQLite3)
ab_gtest(retention_test e2e/retention_test.cc)
target_link_libraries(retention_test PRIVATE alicebench_cli alicebench_service)
ab_gtest(service_parts_test server/service_parts_test.cc)
target_link_libraries(service_parts_test PRIVATE alicebench_service)
ab_gtest(hostile_watch_test e2e/hostile_watch_test.cc)
target_link_libraries(hostile_watch_test PRIVATE alicebench_cli alicebench_service)
ab_gtest(hostile_damage_test e2e/hostile_damage_test.cc)
target_link_libraries(hostile_damage_test PRIVATE alicebench_cli alicebench_service SQLite::SQLite3)
ab_gtest(restart_test e2e/restart_test.cc)
target_link_libraries(restart_test PRIVATE alicebench_cli SQLite::SQLite3)
target_compile_definitions(restart_test PRIVATE ALICEBENCH_SERVER_BIN="$<TARGET_FILE:alicebench-server>")
add_dependencies(restart_test alicebench-server)
ab_gtest(workers_test e2e/workers_test.cc)
target_link_libraries(workers_test PRIVATE alicebench_cli alicebench_service)
target_compile_definitions(workers_test PRIVATE ALICEBENCH_SERVER_BIN="$<TARGET_FILE:alicebench-server>"
                           ALICEBENCH_WORKER_BIN="$<TARGET_FILE:alicebench-worker>")
add_dependencies(workers_test alicebench-server alicebench-worker)
ab_gtest(bad_input_test e2e/bad_input_test.cc)
target_link_libraries(bad_input_test PRIVATE alicebench_cli alicebench_service)
ab_gtest(hostile_sizes_test e2e/hostile_sizes_test.cc)
target_link_libraries(hostile_sizes_test PRIVATE alicebench_cli alicebench_service)
# TLS, tokens and roles (docs/security.md); certificates made by openssl at test time.
ab_gtest(security_test e2e/security_test.cc)
target_link_libraries(security_test PRIVATE alicebench_cli alicebench_service)
target_compile_definitions(security_test PRIVATE ALICEBENCH_SERVER_BIN="$<TARGET_FILE:alicebench-server>")
add_dependencies(security_test alicebench-server)
ab_gtest(python_client_test e2e/python_client_test.cc)
target_link_libraries(python_client_test PRIVATE alicebench_cli alicebench_service)
ab_gtest(dean_estimation_test worker/controllers/dean/dean_estimation_test.cc)
target_link_libraries(dean_estimation_test PRIVATE nlohmann_json::nlohmann_json)
ab_gtest(dean_ofu_test worker/controllers/dean/dean_ofu_test.cc)
target_link_libraries(dean_ofu_test PRIVATE nlohmann_json::nlohmann_json)
ab_gtest(sdp_test worker/solvers/sdp_test.cc)
ab_gtest(sls_test worker/controllers/dean/sls_test.cc)
target_link_libraries(sls_test PRIVATE nlohmann_json::nlohmann_json)
ab_gtest(dean_ts_test worker/controllers/dean/dean_ts_test.cc)
target_link_libraries(dean_ts_test PRIVATE nlohmann_json::nlohmann_json)  # dean_test_util.h
ab_gtest(dean_schedule_test worker/controllers/dean/dean_schedule_test.cc)
target_link_libraries(dean_schedule_test PRIVATE nlohmann_json::nlohmann_json)
ab_gtest(dean_protocol_test worker/controllers/dean/dean_protocol_test.cc)
target_link_libraries(dean_protocol_test PRIVATE nlohmann_json::nlohmann_json)
ab_gtest(cli_test e2e/cli_test.cc)
target_link_libraries(cli_test PRIVATE alicebench_service nlohmann_json::nlohmann_json)
target_compile_definitions(cli_test PRIVATE ALICEBENCH_CLI_BIN="$<TARGET_FILE:alicebench>")
add_dependencies(cli_test alicebench)
# The systemd units of deploy/systemd/, rendered as an install renders them, with the build's
# binaries (tests/deploy/systemd_units_test.sh); the Kubernetes CronJob of the same schedule.
add_test(NAME systemd_units COMMAND bash ${PROJECT_SOURCE_DIR}/tests/deploy/systemd_units_test.sh
         ${PROJECT_SOURCE_DIR} $<TARGET_FILE:alicebench-server> $<TARGET_FILE:alicebench>
         $<TARGET_FILE:alicebench-worker>)
add_test(NAME k8s_regress_cronjob COMMAND ${ALICEBENCH_PYTHON}
         ${PROJECT_SOURCE_DIR}/tests/deploy/k8s_cronjob_test.py ${PROJECT_SOURCE_DIR})
# The kustomize bases of deploy/k8s/ (server, workers, sweep), rendered and checked against the
# built binaries' flags (tests/deploy/k8s_manifests_test.py).
add_test(NAME k8s_manifests COMMAND ${ALICEBENCH_PYTHON}
         ${PROJECT_SOURCE_DIR}/tests/deploy/k8s_manifests_test.py ${PROJECT_SOURCE_DIR}
         $<TARGET_FILE:alicebench-server> $<TARGET_FILE:alicebench-worker>)
# Fuzzing the spec parser and validator (tests/fuzz/spec_fuzz.cc). The corpus driver runs the
# fuzz entry point over the seed corpus and the bad-input corpus in every build; the libFuzzer
# binary needs clang and a tree configured for it (docs/cli.md, "Fuzzing"):
#   CC=clang CXX=clang++ cmake -B build-fuzz -G Ninja -DALICEBENCH_FUZZ=ON \
#     -DCMAKE_CXX_FLAGS=-fsanitize=fuzzer-no-link,address,undefined -DALICEBENCH_BUILD_BENCH=OFF
# ab_fuzz_corpus(name dir...): tests/fuzz/<name>.cc's entry point over every file of the
# directories, as test <name>_corpus.
function(ab_fuzz_corpus name)
  add_executable(${name}_corpus fuzz/${name}.cc fuzz/corpus_driver.cc)
  target_link_libraries(${name}_corpus PRIVATE alicebench_service)
  add_test(NAME ${name}_corpus COMMAND ${name}_corpus ${ARGN})
endfunction()
ab_fuzz_corpus(spec_fuzz ${PROJECT_SOURCE_DIR}/tests/fuzz/corpus ${PROJECT_SOURCE_DIR}/tests/data/bad_specs
               ${PROJECT_SOURCE_DIR}/tests/data/hostile_specs)
ab_fuzz_corpus(trial_blob_fuzz ${PROJECT_SOURCE_DIR}/tests/fuzz/trial_blob_corpus)
option(ALICEBENCH_FUZZ "Build the libFuzzer targets spec_fuzz and trial_blob_fuzz (clang only)" OFF)
if(ALICEBENCH_FUZZ)
  # ab_fuzz(name found seed...): the libFuzzer binary of tests/fuzz/<name>.cc and test <name>_run,
  # bounded: 60 s of fuzzing from the seed corpora; each input gets 10 s and 2 GB at most.
  # libFuzzer writes new inputs to its first corpus directory: `found` in the build tree, not
  # the source tree's seed corpora (listed after it, read only).
  function(ab_fuzz name found)
    add_executable(${name} fuzz/${name}.cc)
    target_link_libraries(${name} PRIVATE alicebench_service)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
    file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/${found})
    add_test(NAME ${name}_run COMMAND ${CMAKE_COMMAND} -E env ASAN_OPTIONS=detect_leaks=0
             $<TARGET_FILE:${name}> -max_total_time=60 -timeout=10 -rss_limit_mb=2048
             -artifact_prefix=${CMAKE_CURRENT_BINARY_DIR}/ ${CMAKE_CURRENT_BINARY_DIR}/${found}
             ${ARGN})
    set_tests_properties(${name}_run PROPERTIES TIMEOUT 300)
  endfunction()
  ab_fuzz(spec_fuzz fuzz_corpus ${PROJECT_SOURCE_DIR}/tests/fuzz/corpus)
  # The trial blob codec (server/trial_codec.h). Its new inputs go to trial_blob_fuzz_found
  # (a directory named trial_blob_fuzz_corpus would clash with the corpus driver's binary).
  ab_fuzz(trial_blob_fuzz trial_blob_fuzz_found ${PROJECT_SOURCE_DIR}/tests/fuzz/trial_blob_corpus)
endif()
