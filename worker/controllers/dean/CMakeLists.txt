# alicebench_dean: the baselines of Dean et al. 2018 on their protocol (SPEC section 4): the
# shared epoch loop and estimation, nominal, ofu, ts, sls_fir and sls_cl.
add_library(alicebench_dean STATIC
  dean_protocol.cc
  estimation.cc
  nominal.cc
  ofu.cc
  sls.cc
  ts.cc
)
target_link_libraries(alicebench_dean
  PUBLIC alicebench_controllers alicebench_model alicebench_solvers
  PRIVATE alicebench_common alicebench_stats absl::strings)
target_compile_options(alicebench_dean PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_dean PROPERTIES POSITION_INDEPENDENT_CODE ON)
