cmake_minimum_required(VERSION 3.25)
project(blobtex VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# Release: -O2 plus the host's vector units (AVX2 on our machines); the library is built where it runs.
set(CMAKE_CXX_FLAGS_RELEASE "-O2 -DNDEBUG")
option(BLOBTEX_NATIVE "Compile for the host CPU (-march=native)" ON)
if(BLOBTEX_NATIVE)
  add_compile_options(-march=native)
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(TBB REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)
find_package(ZLIB REQUIRED)  # stb's PNG writer deflates with it (src/texture/png_encode.cpp)

# The library: every source under src/, one folder per concept.
file(GLOB_RECURSE BLOBTEX_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/*.cpp)
add_library(blobtex STATIC ${BLOBTEX_SOURCES})
target_include_directories(blobtex PUBLIC ${PROJECT_SOURCE_DIR}/include PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(blobtex PUBLIC Eigen3::Eigen TBB::tbb PRIVATE nlohmann_json::nlohmann_json PkgConfig::STB ZLIB::ZLIB TinyGLTF::TinyGLTF)
# Nothing reads errno after a math call. With errno, GCC guards every square root with a branch
# to a libm call, and loops that take one (metaball and ring kernels) cannot vectorize. Results
# are the same bits: the square root itself is the same instruction.
target_compile_options(blobtex PRIVATE -fno-math-errno)
# The tracer's scalar steps (particle.cpp) and its four-lane batch steps (lanes.cpp) must round
# alike. With contraction GCC fuses a*b + c*d into an FMA on either product, and it took a
# different one in each (argument order in Eigen's packet code), so neither fuses.
set_source_files_properties(${PROJECT_SOURCE_DIR}/src/particles/particle.cpp ${PROJECT_SOURCE_DIR}/src/particles/lanes.cpp
                            PROPERTIES COMPILE_OPTIONS -ffp-contract=off)

# The rasterizer's coverage rows (triangles.cpp) vectorize only with both: without trapping math
# a comparison or division may be computed where its result is not taken (if-conversion), and
# -O2's very cheap cost model takes no loop whose trip count is unknown. Same bits: neither
# changes what an operation rounds to, only whether FP exception flags may be raised.
# (src/field/window.cpp asks for the same with a pragma.)
set_source_files_properties(${PROJECT_SOURCE_DIR}/src/render/triangles.cpp
                            PROPERTIES COMPILE_OPTIONS "-fno-trapping-math;-fvect-cost-model=dynamic")

add_executable(blobtex_cli ${PROJECT_SOURCE_DIR}/apps/blobtex/main.cpp)
file(GLOB BLOBTEX_APP_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/apps/blobtex/*.cpp)
target_sources(blobtex_cli PRIVATE ${BLOBTEX_APP_SOURCES})
set_target_properties(blobtex_cli PROPERTIES OUTPUT_NAME blobtex)
target_link_libraries(blobtex_cli PRIVATE blobtex CLI11::CLI11 nlohmann_json::nlohmann_json)
target_include_directories(blobtex_cli PRIVATE ${PROJECT_SOURCE_DIR}/src)  # common/malloc_tuning.hpp

option(BLOBTEX_TESTS "Build the tests" ON)
if(BLOBTEX_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
option(BLOBTEX_BENCH "Build the benchmarks" ON)
if(BLOBTEX_BENCH)
  add_subdirectory(bench)
endif()
