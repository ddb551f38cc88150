# alicebench_model: what a job is, before anything runs: spec parsing (spec_io), sweep expansion
# (sweep) and validation (validate), proto <-> Eigen, the schedule type (dynamics), the per-trial records (trial) and
# the random streams (rng, numpy_random).
add_library(alicebench_model STATIC
  numpy_random.cc
  quote.cc
  rng.cc
  spec_io.cc
  sweep.cc
  trial.cc
  validate.cc
)
# numpy's legacy generator is replayed bit for bit: no fused multiply-adds there (numpy's own
# build for the baseline ISA has none), whatever -march a developer passes.
set_source_files_properties(numpy_random.cc PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
# A sweep's range points are numpy.linspace's k * step + start, unfused, whatever -march says.
set_source_files_properties(sweep.cc PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
target_link_libraries(alicebench_model
  PUBLIC alicebench_linalg alicebench_proto absl::status absl::statusor
  PRIVATE alicebench_common absl::strings nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus)
target_compile_options(alicebench_model PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_model PROPERTIES POSITION_INDEPENDENT_CODE ON)
