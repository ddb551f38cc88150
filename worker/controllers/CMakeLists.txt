# alicebench_controllers: the Controller interface and the algorithms that need no estimate
# (alice, optimal). The registry that makes them from a spec is worker/experiment/algorithms.h.
add_library(alicebench_controllers STATIC
  alice.cc
)
target_link_libraries(alicebench_controllers
  PUBLIC alicebench_model alicebench_solvers)
target_compile_options(alicebench_controllers PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_controllers PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_subdirectory(dean)
