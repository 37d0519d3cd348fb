// The OpenPbrSurface parameters a shading program may drive, by their OpenPBR names
// (colours and vectors 3 components, floats 1; geometry_thin_walled reads > 0.5). The
// geometry_* spellings of normal, coat_normal and tangent are accepted too.
#pragma once

#include <string>

#include "materials/openpbr.h"

namespace tessera {

// Index of the parameter called `name`, or -1.
int openpbr_input_index(const std::string &name);
int openpbr_input_count();
int openpbr_input_components(int index);
const char *openpbr_input_name(int index);
// Sets parameter `index` of m from v[0..components).
void set_openpbr_input(OpenPbrSurface *m, int index, const float *v);
// Whether the parameter feeds the emission (emission_luminance, emission_color).
bool openpbr_input_is_emission(int index);
// Whether OpenPbrConstants (materials/openpbr.h) read the parameter: all but those listed
// as per-point only in openpbr_inputs.cpp (a test changes each of those and checks the
// constants do not move).
bool openpbr_input_feeds_constants(int index);

}  // namespace tessera
