# alicebench_common: the few helpers every layer shares (one hash, one pair of status macros,
# one clock, one field error, one reader of certificate and secret files, one loopback test).
# Header-only; server/ and client/ reach it through the engine's include path.
add_library(alicebench_common INTERFACE)
target_include_directories(alicebench_common INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(alicebench_common INTERFACE absl::status absl::statusor absl::strings absl::cord)
