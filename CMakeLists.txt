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
# Texture lookups go through OpenImageIO's TextureSystem (Debian's libopenimageio-dev).
# Found by hand: Debian's OpenImageIOConfig.cmake names /usr/include/opencv4 among the
# target's include directories, which CMake rejects where OpenCV's headers are absent.
find_path(OIIO_INCLUDE_DIR OpenImageIO/texture.h REQUIRED)
find_library(OIIO_LIBRARY OpenImageIO REQUIRED)
find_library(OIIO_UTIL_LIBRARY OpenImageIO_Util REQUIRED)

set(CORE renderer/core)
set(TESSERA_KERNEL_SOURCES
  ${CORE}/math/transform.cpp
  ${CORE}/sampling/alias_table.cpp
  ${CORE}/sampling/pixel_filter.cpp
  ${CORE}/materials/ggx_albedo.cpp
  ${CORE}/materials/preview_surface.cpp
  ${CORE}/materials/openpbr.cpp
  ${CORE}/materials/sheen.cpp
  ${CORE}/materials/piecewise_fresnel.cpp
  ${CORE}/materials/thin_film.cpp
  ${CORE}/lights/light.cpp
  ${CORE}/lights/sphere.cpp
  ${CORE}/lights/rect.cpp
  ${CORE}/lights/disk.cpp
  ${CORE}/lights/cylinder.cpp
  ${CORE}/lights/distant.cpp
  ${CORE}/lights/dome.cpp
  ${CORE}/lights/light_texture.cpp
  ${CORE}/lights/triangle.cpp
  ${CORE}/camera/camera.cpp
  ${CORE}/geometry/scene.cpp
  ${CORE}/geometry/scene_queries.cpp
  ${CORE}/geometry/scene_lights.cpp
  ${CORE}/film/film.cpp
  ${CORE}/shading/ops_color.cpp
  ${CORE}/shading/ops_geometry.cpp
  ${CORE}/shading/ops_math.cpp
  ${CORE}/shading/ops_noise.cpp
  ${CORE}/shading/program.cpp
  ${CORE}/shading/shade.cpp
  ${CORE}/shading/openpbr_inputs.cpp
  ${CORE}/shading/textures.cpp
  ${CORE}/integrator/lane_lights.cpp
  ${CORE}/integrator/lane_materials.cpp
  ${CORE}/integrator/shading_frame.cpp
  ${CORE}/shading/texture_resident.cpp
  ${CORE}/integrator/path_stream.cpp
  ${CORE}/integrator/path_tracer.cpp
  ${CORE}/integrator/render.cpp
  ${CORE}/volumes/grid.cpp
  ${CORE}/volumes/volume.cpp
  ${CORE}/volumes/tracking.cpp
  ${CORE}/volumes/vdb_io.cpp
)
set(TESSERA_BINDING_SOURCES
  ${CORE}/bindings/module.cpp
  ${CORE}/bindings/structs.cpp
  ${CORE}/bindings/volumes.cpp
  ${CORE}/bindings/scene.cpp
  ${CORE}/bindings/render.cpp
  ${CORE}/bindings/shading.cpp
  ${CORE}/bindings/test_entry_points.cpp
)
# The lanes' arithmetic must round as the scalar code's does: no fused multiply-adds
# anywhere (the baseline target has none to fuse; the AVX-512 one would).
set(TESSERA_FP_OPTIONS -ffp-contract=off)
# -fno-math-errno lets sqrt/fma inline; it changes no result. No -march=native and no
# -ffast-math: every worker of a farm must compute bit-identical pixels.
set(TESSERA_WARNINGS -Wall -Wextra -Wno-unused-parameter -Wno-psabi)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # GCC's default growth limits stop inlining the small vector helpers (normalize,
  # Frame::to_world) into the path tracer's large functions; as calls, their Vec3
  # arguments round-trip through the stack. Measured: 4% faster on the Cornell box.
  # Link-time optimisation inlines again at link time, so the link takes them too.
  set(TESSERA_INLINE_PARAMS --param=inline-unit-growth=400 --param=large-function-growth=1000
      --param=max-inline-insns-single=400)
endif()
# -DTESSERA_NO_IPO=ON keeps every function's symbol (for callgrind/perf profiles).
option(TESSERA_NO_IPO "build the kernel without link-time optimisation" OFF)
include(CheckIPOSupported)
check_ipo_supported(RESULT TESSERA_IPO OUTPUT TESSERA_IPO_MESSAGE)

# The Makefile installs the modules into the checkout's renderer/ folder (the venv links it
# as tessera.renderer); a wheel build (scikit-build-core sets SKBUILD) into tessera/renderer.
if(SKBUILD)
  set(TESSERA_MODULE_DESTINATION tessera/renderer)
else()
  set(TESSERA_MODULE_DESTINATION renderer)
endif()

# The core is built twice from the same sources: for baseline x86-64, and for x86-64-v4
# (AVX-512), where the path stream's lanes run 16 wide. Both compute the same bits
# (tests/core/test_path_stream.py); renderer/_core.py imports the one the CPU can run.
function(tessera_core_module MODULE ARCH_OPTIONS)
  set(KERNEL tessera_kernel${MODULE})
  add_library(${KERNEL} STATIC ${TESSERA_KERNEL_SOURCES})
  target_include_directories(${KERNEL} PUBLIC ${CORE})
  target_include_directories(${KERNEL} SYSTEM PUBLIC ${OPENVDB_INCLUDE_DIR})
  target_include_directories(${KERNEL} SYSTEM PRIVATE ${OIIO_INCLUDE_DIR})
  target_link_libraries(${KERNEL} PUBLIC embree TBB::tbb ${OPENVDB_LIBRARY} ${IMATH_LIBRARY} ${OIIO_LIBRARY}
                        ${OIIO_UTIL_LIBRARY})
  target_compile_options(${KERNEL} PRIVATE ${TESSERA_WARNINGS} -fno-math-errno ${TESSERA_FP_OPTIONS}
                         ${ARCH_OPTIONS} ${TESSERA_INLINE_PARAMS})
  # The kernel lives inside the Python module, where nothing replaces its functions: with
  # -fno-semantic-interposition its calls skip the PLT and inline across files. (Hidden
  # visibility would do the same, but OpenVDB's grid registry needs its template
  # instantiations visible.)
  target_compile_options(${KERNEL} PRIVATE -fno-semantic-interposition)
  if(TESSERA_IPO AND NOT TESSERA_NO_IPO)
    # Link-time optimisation inlines the small per-light and per-lobe functions across files.
    set_property(TARGET ${KERNEL} PROPERTY INTERPROCEDURAL_OPTIMIZATION TRUE)
  endif()
  # NOSTRIP keeps the symbol table, so profilers and debuggers name the core's functions.
  nanobind_add_module(${MODULE} NB_STATIC NOSTRIP ${TESSERA_BINDING_SOURCES})
  target_compile_definitions(${MODULE} PRIVATE TESSERA_MODULE_NAME=${MODULE})
  target_compile_options(${MODULE} PRIVATE ${TESSERA_FP_OPTIONS} ${ARCH_OPTIONS})
  target_link_libraries(${MODULE} PRIVATE ${KERNEL})
  target_link_options(${MODULE} PRIVATE ${TESSERA_INLINE_PARAMS} ${ARCH_OPTIONS} -Wno-psabi)
  install(TARGETS ${MODULE} LIBRARY DESTINATION ${TESSERA_MODULE_DESTINATION})
endfunction()

tessera_core_module(_core_baseline "")
tessera_core_module(_core_avx512 "-march=x86-64-v4")
