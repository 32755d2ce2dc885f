/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef spineregGroupwise_h
#define spineregGroupwise_h

#include "itkSpineRegUltrasoundRegistration.h"
#include "spineregArguments.h"

namespace spinereg
{
/** register-us --optimizer, the rigid step's optimiser in both modes: cmaes
 * (the default) or one-plus-one; throws UsageError otherwise. */
itk::spinereg::UltrasoundRigidRegistrationOptions::OptimizerType
ParseUltrasoundRigidOptimizer(const Arguments & a);

/** register-us / evaluate us --measure LIST and --patch-mm LIST: the rigid
 * levels' similarity (simulation, simulation-patches, patches, beam-patches;
 * UltrasoundRigidRegistrationOptions::MeasureType) and patch half-widths (mm),
 * the last value repeating; absent options keep the library's defaults.
 * Throws UsageError naming the option on a bad value. */
void
ParseUltrasoundRigidMeasures(const Arguments & a, itk::spinereg::UltrasoundRigidRegistrationOptions & options);

/** The --measure / --patch-mm entries of a command's option table. */
std::vector<OptionSpec>
UltrasoundRigidMeasureOptionSpecs();

/** `spinereg register-us --mode groupwise [--sigma S]`: rigid LC2
 * initialisation, then per-vertebra BCLC2 registration (CMA-ES); writes
 * OUT/rigid.tfm and OUT/vertebra_<label>.tfm (and --report). */
int
RunRegisterUSGroupwise(const Arguments & a);

/** `spinereg evaluate groupwise --data DIR`: random global starts; per start,
 * rigid alone and groupwise for sigma = 0, 0.5, 1, 2 from the same rigid
 * result; per-vertebra TRE mean/std, overall, success rate (every vertebra
 * < 3 mm), time, and E at the true per-vertebra poses under both rest poses.
 * --protocol case (the default: existing cases and scripts keep their
 * meaning) registers the case as it is, i.e. a case whose ultrasound shows
 * per-vertebra perturbations or a curvature change (spinereg_gw_case).
 * --protocol thesis (Gill 2009 ch. 4) is for a natural case (e.g. one written by `spinereg phantom --out full`):
 * per start every CT vertebra v is moved by its own uniform
 * +-perturb-mm / +-perturb-deg transform P_v about its centroid
 * (PerturbVertebraeOnCTGrid, CT and labels on the CT grid), v's truth becomes
 * P_v^-1 o truth_v, and the perturbed CT is registered to the case's
 * ultrasound. Its springs rest in the natural CT's shape (--rest-shape
 * natural, the default: the rest-shape map of v is P_v, so the truth has
 * E = 0 under rest pose ct, as in the thesis, which applies the perturbation
 * as each vertebra's starting transform and measures the springs from the
 * CT's own shape) or in the perturbed CT's (--rest-shape perturbed);
 * --perturb-mm / --perturb-deg bound P_v (5, 5) and --write-perturbed DIR
 * writes the first start's perturbed spine as a case (all thesis only).
 * --rest-pose ct (default) or axial-distance, either protocol.
 * --levels L2-L4 registers only those vertebrae (either protocol).
 * --sigmas, --rigid-shrink, --gw-shrink, --gw-evaluations and --patch
 * change the rows' settings (defaults: the library's, the levels' shrink
 * factors from the ultrasound's spacing, ShrinkFactorsForSpacing). */
int
RunEvaluateGroupwise(const Arguments & a);
} // namespace spinereg

#endif
