// HandSculpt's core: include this for the whole C++ API.
#pragma once

#include "handsculpt/binding.hpp"
#include "handsculpt/blend.hpp"
#include "handsculpt/bspline.hpp"
#include "handsculpt/earlier.hpp"
#include "handsculpt/exact_hit.hpp"
#include "handsculpt/grid.hpp"
#include "handsculpt/limits.hpp"
#include "handsculpt/locator.hpp"
#include "handsculpt/parallel.hpp"
#include "handsculpt/projection.hpp"
#include "handsculpt/surface.hpp"
