cmake_minimum_required(VERSION 3.18)
project(tessera_core LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

# ccache makes a rebuild after a small change take seconds (and CI's clean clone cheap).
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)
if(NOT nanobind_DIR)
  execute_process(COMMAND ${Python_EXECUTABLE} -m nanobind --cmake_dir
                  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_DIR)
endif()
find_package(nanobind CONFIG REQUIRED)
find_package(embree 3 REQUIRED)
find_package(TBB REQUIRED)
# OpenVDB's own find module insists on Boost components the headers do not need; the
# library and Imath are all the core links (NanoVDB is header-only).
find_library(OPENVDB_LIBRARY openvdb REQUIRED)
find_library(IMATH_LIBRARY NAMES Imath Imath-3_1 REQUIRED)
find_path(OPENVDB_INCLUDE_DIR openvdb/openvdb.h REQUIRED)

set(CORE renderer/core)
add_library(tessera_kernel STATIC
  ${CORE}/math/transform.cpp
  ${CORE}/sampling/alias_table.cpp
  ${CORE}/sampling/pixel_filter.cpp
  ${CORE}/materials/ggx_albedo.cpp
  ${CORE}/materials/preview_surface.cpp
  ${CORE}/lights/light.cpp
  ${CORE}/lights/sphere.cpp
  ${CORE}/lights/rect.cpp
  ${CORE}/lights/disk.cpp
  ${CORE}/lights/cylinder.cpp
  ${CORE}/lights/distant.cpp
  ${CORE}/lights/dome.cpp
  ${CORE}/lights/mesh_emitter.cpp
  ${CORE}/camera/camera.cpp
  ${CORE}/geometry/scene.cpp
  ${CORE}/film/film.cpp
  ${CORE}/integrator/path_tracer.cpp
  ${CORE}/integrator/render.cpp
  ${CORE}/volumes/grid.cpp
  ${CORE}/volumes/volume.cpp
  ${CORE}/volumes/tracking.cpp
  ${CORE}/volumes/vdb_io.cpp
)
target_include_directories(tessera_kernel PUBLIC ${CORE})
target_include_directories(tessera_kernel SYSTEM PUBLIC ${OPENVDB_INCLUDE_DIR})
target_link_libraries(tessera_kernel PUBLIC embree TBB::tbb ${OPENVDB_LIBRARY} ${IMATH_LIBRARY})
# -fno-math-errno lets sqrt/fma inline; it changes no result. No -march=native and no
# -ffast-math: every worker of a farm must compute bit-identical pixels.
target_compile_options(tessera_kernel PRIVATE -Wall -Wextra -Wno-unused-parameter -fno-math-errno)
# The kernel lives inside the Python module, where nothing replaces its functions: with
# -fno-semantic-interposition its calls skip the PLT and inline across files. (Hidden
# visibility would do the same, but OpenVDB's grid registry needs its template
# instantiations visible.)
target_compile_options(tessera_kernel PRIVATE -fno-semantic-interposition)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # GCC's default growth limits stop inlining the small vector helpers (normalize,
  # Frame::to_world) into the path tracer's large functions; as calls, their Vec3
  # arguments round-trip through the stack. Measured: 4% faster on the Cornell box.
  # Link-time optimisation inlines again at link time, so the link takes them too.
  set(TESSERA_INLINE_PARAMS --param=inline-unit-growth=400 --param=large-function-growth=1000
      --param=max-inline-insns-single=400)
  target_compile_options(tessera_kernel PRIVATE ${TESSERA_INLINE_PARAMS})
endif()
# -DTESSERA_NO_IPO=ON keeps every function's symbol (for callgrind/perf profiles).
option(TESSERA_NO_IPO "build the kernel without link-time optimisation" OFF)
include(CheckIPOSupported)
check_ipo_supported(RESULT TESSERA_IPO OUTPUT TESSERA_IPO_MESSAGE)
if(TESSERA_IPO AND NOT TESSERA_NO_IPO)
  # Link-time optimisation inlines the small per-light and per-lobe functions across files.
  set_property(TARGET tessera_kernel PROPERTY INTERPROCEDURAL_OPTIMIZATION TRUE)
endif()

# NOSTRIP keeps the symbol table, so profilers and debuggers name the core's functions.
nanobind_add_module(_core NB_STATIC NOSTRIP ${CORE}/bindings/module.cpp)
target_link_libraries(_core PRIVATE tessera_kernel)
target_link_options(_core PRIVATE ${TESSERA_INLINE_PARAMS})
install(TARGETS _core LIBRARY DESTINATION renderer)
