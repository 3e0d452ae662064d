# (e) The Google Benchmark executable.
find_package(benchmark REQUIRED)
add_executable(oitrack_bench bench_main.cpp)
target_link_libraries(oitrack_bench PRIVATE oitrack::core benchmark::benchmark_main)
