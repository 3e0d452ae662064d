# (e) The Google Benchmark executable.
find_package(benchmark REQUIRED)
add_executable(oitrack_bench bench_main.cpp)
target_link_libraries(oitrack_bench PRIVATE oitrack::core benchmark::benchmark_main)

# Opt-in: tune the benchmark for the build machine (not portable; off by
# default so the published numbers are those of the portable build).
option(OITRACK_BENCH_NATIVE "Build oitrack_bench with -march=native" OFF)
if(OITRACK_BENCH_NATIVE AND CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(oitrack_bench PRIVATE -march=native)
endif()
