# The C and C++ hosts of covrank, built against libcovrank (the C ABI of the Rust client).
#
# From the repository root:
#   cmake -S host_example -B build && cmake --build build && ctest --test-dir build
# builds the Rust library and the `covrank` binary through cargo, the hosts with
# -Wall -Wextra -Werror, and runs each against a live `covrank serve` that its test starts and
# stops. -DCOVRANK_SANITIZE=ON builds the hosts with -fsanitize=address,undefined.
# `cmake --install build --prefix P` installs the library, the headers, a CMake package
# (find_package(covrank) -> covrank::covrank) and a pkg-config file (covrank.pc).
cmake_minimum_required(VERSION 3.16)
project(covrank_hosts VERSION 0.1.0 LANGUAGES C CXX)

option(COVRANK_SANITIZE "build the C and C++ hosts with -fsanitize=address,undefined" OFF)
# `test` reuses what `cargo test --workspace` built (optimised, with debug info); `release` for
# measurements
set(COVRANK_CARGO_PROFILE "test" CACHE STRING "cargo profile of libcovrank and the covrank binary")

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

get_filename_component(COVRANK_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/.." ABSOLUTE)
find_program(CARGO cargo HINTS "$ENV{HOME}/.cargo/bin")
if(NOT CARGO)
  message(FATAL_ERROR "cargo not found: install Rust (https://rustup.rs)")
endif()
if(DEFINED ENV{CARGO_TARGET_DIR})
  set(COVRANK_CARGO_TARGET "$ENV{CARGO_TARGET_DIR}")
else()
  set(COVRANK_CARGO_TARGET "${COVRANK_ROOT}/target")
endif()
if(COVRANK_CARGO_PROFILE STREQUAL "dev" OR COVRANK_CARGO_PROFILE STREQUAL "test")
  set(COVRANK_CARGO_OUT "${COVRANK_CARGO_TARGET}/debug")
elseif(COVRANK_CARGO_PROFILE STREQUAL "bench")
  set(COVRANK_CARGO_OUT "${COVRANK_CARGO_TARGET}/release")
else()
  set(COVRANK_CARGO_OUT "${COVRANK_CARGO_TARGET}/${COVRANK_CARGO_PROFILE}")
endif()
set(COVRANK_STATIC_LIB "${COVRANK_CARGO_OUT}/libcovrank.a")
set(COVRANK_SHARED_LIB "${COVRANK_CARGO_OUT}/libcovrank.so")
set(COVRANK_EXE "${COVRANK_CARGO_OUT}/covrank")
set(COVRANK_INCLUDE_DIRS "${COVRANK_ROOT}/component/include" "${COVRANK_ROOT}/ipc_types/include")

# cargo decides what is stale; one invocation builds the library and the service binary
add_custom_target(covrank_cargo ALL
  COMMAND "${CARGO}" build --locked --manifest-path "${COVRANK_ROOT}/Cargo.toml"
          --profile "${COVRANK_CARGO_PROFILE}" -p covrank-capi -p covrank
  BYPRODUCTS "${COVRANK_STATIC_LIB}" "${COVRANK_SHARED_LIB}" "${COVRANK_EXE}"
  WORKING_DIRECTORY "${COVRANK_ROOT}"
  COMMENT "cargo build -p covrank-capi -p covrank (${COVRANK_CARGO_PROFILE})"
  USES_TERMINAL)

find_package(Threads REQUIRED)
# what a Rust static library needs from the C runtime on Linux (rustc --print native-static-libs)
set(COVRANK_NATIVE_LIBS Threads::Threads ${CMAKE_DL_LIBS} m rt)

add_library(covrank_static STATIC IMPORTED GLOBAL)
set_target_properties(covrank_static PROPERTIES IMPORTED_LOCATION "${COVRANK_STATIC_LIB}")
target_include_directories(covrank_static INTERFACE ${COVRANK_INCLUDE_DIRS})
target_link_libraries(covrank_static INTERFACE ${COVRANK_NATIVE_LIBS})
add_dependencies(covrank_static covrank_cargo)
add_library(covrank::covrank ALIAS covrank_static)

set(COVRANK_WARNINGS -Wall -Wextra -Werror)
set(COVRANK_SANITIZERS -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)

function(covrank_host name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE covrank::covrank)
  target_compile_options(${name} PRIVATE ${COVRANK_WARNINGS})
  if(COVRANK_SANITIZE)
    target_compile_options(${name} PRIVATE ${COVRANK_SANITIZERS})
    target_link_options(${name} PRIVATE ${COVRANK_SANITIZERS})
  endif()
endfunction()

covrank_host(covrank_host_c c/host.c)
covrank_host(covrank_misuse c/misuse.c)
covrank_host(covrank_layout_check c/layout_check.c)
covrank_host(covrank_latency_c c/latency.c)
covrank_host(covrank_host_cpp cpp/host.cpp)

# ---- tests: each against its own live service (unique prefix, sleep mode)
enable_testing()
set(COVRANK_SCENARIO "${COVRANK_ROOT}/examples/scenarios/small.toml")
set(COVRANK_WITH_SERVICE "${CMAKE_CURRENT_SOURCE_DIR}/cmake/with_service.sh")
set(COVRANK_TAG "")
if(COVRANK_SANITIZE)
  set(COVRANK_TAG "_asan")
endif()

function(covrank_service_test name)
  add_test(NAME ${name}
    COMMAND "${COVRANK_WITH_SERVICE}" "${COVRANK_EXE}" "${COVRANK_SCENARIO}" "capi${COVRANK_TAG}_${name}" sleep ${ARGN})
  # under COVRANK_SANITIZE: leaks are errors too, and the first report ends the program
  set_tests_properties(${name} PROPERTIES TIMEOUT 120
    ENVIRONMENT "ASAN_OPTIONS=detect_leaks=1:abort_on_error=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
endfunction()

add_test(NAME layout_check COMMAND covrank_layout_check)
covrank_service_test(host_c -- $<TARGET_FILE:covrank_host_c> @PREFIX@)
covrank_service_test(host_cpp -- $<TARGET_FILE:covrank_host_cpp> @PREFIX@)
foreach(case null destroyed wrong-thread short-buffer unknown-prefix unknown-instrument second-controller)
  covrank_service_test(misuse_${case} -- $<TARGET_FILE:covrank_misuse> ${case} @PREFIX@)
endforeach()
covrank_service_test(misuse_service-dies --expect-dead -- $<TARGET_FILE:covrank_misuse> service-dies @PREFIX@)

# ---- install: library, headers, CMake package, pkg-config
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
install(FILES "${COVRANK_STATIC_LIB}" "${COVRANK_SHARED_LIB}" DESTINATION "${CMAKE_INSTALL_LIBDIR}")
install(FILES "${COVRANK_ROOT}/component/include/covrank.h" "${COVRANK_ROOT}/component/include/covrank.hpp"
              "${COVRANK_ROOT}/ipc_types/include/covrank_ipc.h"
        DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}")
configure_package_config_file(cmake/covrankConfig.cmake.in "${CMAKE_CURRENT_BINARY_DIR}/covrankConfig.cmake"
  INSTALL_DESTINATION "${CMAKE_INSTALL_LIBDIR}/cmake/covrank"
  PATH_VARS CMAKE_INSTALL_INCLUDEDIR CMAKE_INSTALL_LIBDIR)
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/covrankConfigVersion.cmake"
  VERSION "${PROJECT_VERSION}" COMPATIBILITY SameMinorVersion)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/covrankConfig.cmake" "${CMAKE_CURRENT_BINARY_DIR}/covrankConfigVersion.cmake"
        DESTINATION "${CMAKE_INSTALL_LIBDIR}/cmake/covrank")
configure_file(cmake/covrank.pc.in "${CMAKE_CURRENT_BINARY_DIR}/covrank.pc" @ONLY)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/covrank.pc" DESTINATION "${CMAKE_INSTALL_LIBDIR}/pkgconfig")

# an out-of-tree project finds the installed package (CMake and pkg-config)
add_test(NAME package_consumer
  COMMAND "${CMAKE_COMMAND}" -DBUILD_DIR=${CMAKE_CURRENT_BINARY_DIR} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}
          -DCOVRANK_SANITIZE=${COVRANK_SANITIZE} -P "${CMAKE_CURRENT_SOURCE_DIR}/cmake/consumer_test.cmake")
set_tests_properties(package_consumer PROPERTIES TIMEOUT 300)

# ---- the C host's round trip against the Rust client's, same run (configure with
# -DCOVRANK_CARGO_PROFILE=release for figures)
add_custom_target(latency
  COMMAND "${CARGO}" run --locked --manifest-path "${COVRANK_ROOT}/Cargo.toml" --profile "${COVRANK_CARGO_PROFILE}"
          -p covrank-capi --example latency_c_vs_rust -- $<TARGET_FILE:covrank_latency_c> "${COVRANK_EXE}"
  DEPENDS covrank_latency_c covrank_cargo
  WORKING_DIRECTORY "${COVRANK_ROOT}"
  USES_TERMINAL)
