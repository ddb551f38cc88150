find_package(benchmark REQUIRED CONFIG)
# One line per benchmark binary.
