find_package(GTest REQUIRED)
include(GoogleTest)
# One test program per tests/test_*.cpp (one file per module).
file(GLOB TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE blobtex GTest::gtest_main nlohmann_json::nlohmann_json PkgConfig::STB TinyGLTF::TinyGLTF)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/src ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    BLOBTEX_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    BLOBTEX_CLI="$<TARGET_FILE:blobtex_cli>")
  add_dependencies(${name} blobtex_cli)
  gtest_discover_tests(${name} WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} DISCOVERY_TIMEOUT 60)
endforeach()
