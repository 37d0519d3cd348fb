// Which surface model a material is: what Scene stores per material, what a shading
// program's bindings name, and which BSDF the integrators build at a hit.
#pragma once

#include <cstdint>

namespace tessera {

enum class MaterialKind : uint8_t { preview_surface, openpbr };

}  // namespace tessera
