find_package(benchmark REQUIRED)
# One benchmark program per bench/bench_*.cpp.
file(GLOB BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE blobtex benchmark::benchmark)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/src)  # private headers, for micro-benchmarks
  target_compile_definitions(${name} PRIVATE BLOBTEX_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()
