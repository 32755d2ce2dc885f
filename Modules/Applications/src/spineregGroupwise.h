/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef spineregGroupwise_h
#define spineregGroupwise_h

#include "spineregArguments.h"

namespace spinereg
{
/** `spinereg register-us --mode groupwise [--sigma S]`: rigid LC2
 * initialisation, then per-vertebra BCLC2 registration (CMA-ES); writes
 * OUT/rigid.tfm and OUT/vertebra_<label>.tfm (and --report). */
int
RunRegisterUSGroupwise(const Arguments & a);

/** `spinereg evaluate groupwise --data DIR`: random global starts on a case
 * with per-vertebra perturbations (or a curvature change); per start, rigid
 * alone and groupwise for sigma = 0, 0.5, 1, 2 from the same rigid result;
 * per-vertebra TRE mean/std, overall, success rate (every vertebra < 3 mm),
 * time. --sigmas, --rigid-shrink, --gw-shrink, --gw-evaluations and --patch
 * change the rows' settings (defaults: the library's, the levels' shrink
 * factors from the ultrasound's spacing, ShrinkFactorsForSpacing). */
int
RunEvaluateGroupwise(const Arguments & a);
} // namespace spinereg

#endif
