find_package(GTest REQUIRED CONFIG)
include(GoogleTest)

# Debian's interpreter, where python3-scipy, python3-cvxopt and python3-grpcio live (another
# python3 may come first on PATH).
find_program(ALICEBENCH_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT ALICEBENCH_PYTHON)
  find_program(ALICEBENCH_PYTHON NAMES python3 REQUIRED)
endif()

# ab_gtest(name src...): one gtest binary, its cases registered with CTest.
function(ab_gtest name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE alicebench_engine GTest::gtest_main GTest::gmock)
  target_compile_options(${name} PRIVATE ${ALICEBENCH_WARNINGS})
  target_compile_definitions(${name} PRIVATE
    ALICEBENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}" ALICEBENCH_PYTHON="${ALICEBENCH_PYTHON}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

# One line per test binary (kept one per line so parallel work edits distinct lines).
ab_gtest(trial_test worker/trial_test.cc)
