// renderer._core: the boundary between the Python scene layer and the C++ kernel.
// Flat numpy arrays and small structs in, numpy arrays out (see ../README.md). Each
// part of the module is bound in its own file (bindings.h lists them).
#include <exception>

#include "bindings/bindings.h"
#include "integrator/render.h"
#include "volumes/grid.h"

using namespace tessera;
using namespace tessera::bindings;

NB_MODULE(TESSERA_MODULE_NAME, m) {
  m.doc() = "Tessera's C++ path-tracing core (Embree, TBB).";
  nb::exception<Cancelled>(m, "Cancelled");
  nb::register_exception_translator([](const std::exception_ptr &p, void *) {
    try {
      std::rethrow_exception(p);
    } catch (const VdbFileNotFound &e) {
      PyErr_SetString(PyExc_FileNotFoundError, e.what());
    } catch (const GridNotFound &e) {
      PyErr_SetString(PyExc_KeyError, e.what());
    }
  });

  bind_structs(m);
  bind_volumes(m);
  bind_shading(m);
  nb::class_<Scene> scene = bind_scene(m);
  bind_render(m);
  bind_test_entry_points(m, scene);
}
