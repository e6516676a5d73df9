# A project outside the covrank tree that uses the installed package.
cmake_minimum_required(VERSION 3.16)
project(covrank_consumer LANGUAGES C CXX)
find_package(covrank 0.1 REQUIRED)
add_executable(consumer_c main.c)
target_link_libraries(consumer_c PRIVATE covrank::covrank)
add_executable(consumer_cpp_static main.cpp)
target_compile_features(consumer_cpp_static PRIVATE cxx_std_17)
target_link_libraries(consumer_cpp_static PRIVATE covrank::covrank_static)
