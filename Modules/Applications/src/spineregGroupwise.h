/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef spineregGroupwise_h
#define spineregGroupwise_h

#include "itkSpineRegGroupwiseRegistration.h"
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

/** register-us --mode groupwise / evaluate groupwise: the rigid step's
 * --measure / --patch-mm (ParseUltrasoundRigidMeasures) and the groupwise
 * levels' --gw-measure LIST / --gw-patch-mm LIST. */
void
ParseUltrasoundGroupwiseMeasures(const Arguments & a, itk::spinereg::UltrasoundGroupwiseRegistrationOptions & options);

/** The --measure / --patch-mm entries of a command's option table (and,
 * with `groupwise`, --gw-measure / --gw-patch-mm). */
std::vector<OptionSpec>
UltrasoundRigidMeasureOptionSpecs(bool groupwise = false);

/** The groupwise settings shared by register-us and evaluate groupwise. */
itk::spinereg::UltrasoundGroupwiseRegistrationOptions
DefaultGroupwiseOptions(unsigned threads, unsigned seed, double sigma);

/** --NAME: a comma-separated list of numbers (at least one, `fallback` when
 * absent), each in [lo, hi]; otherwise a usage error. */
std::vector<double>
NumberList(const Arguments & a, const std::string & name, const std::string & fallback, double lo, double hi);

/** The CLI words of ultrasound measures, comma-joined. */
std::string
MeasureWords(const std::vector<itk::spinereg::UltrasoundRigidRegistrationOptions::MeasureType> & measures);

/** The CLI words (joint, vertebra) of the groupwise levels' searches, comma-joined. */
std::string
SearchWords(const std::vector<bool> & vertebraWisePerLevel);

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
 * per-vertebra perturbations or a curvature change (spinereg phantom
 * --perturb-mm, --perturb-deg, --curve-change; the shared cases).
 * --protocol thesis (Gill 2009 ch. 4) is for a natural case (e.g. one written by `spinereg phantom --out full`):
 * per start every CT vertebra v is moved by its own uniform
 * +-perturb-mm / +-perturb-deg transform P_v about its centroid
 * (PerturbVertebraeOnCTGrid, CT and labels on the CT grid), v's truth becomes
 * P_v^-1 o truth_v, and the perturbed CT is registered to the case's
 * ultrasound. Its springs rest in the registered (perturbed) CT's shape
 * (--rest-shape ct, the default: what a user has); --rest-shape oracle rests
 * them in the CT before the perturbation (the rest-shape map of v is P_v, so
 * the truth has E = 0: it knows the answer, for comparison only, and the
 * table says so); --perturb-mm / --perturb-deg bound P_v (5, 5) and
 * --write-perturbed DIR writes the first start's perturbed spine as a case
 * (all thesis only).
 * --rest-pose ct (default) or axial-distance, either protocol.
 * --levels L2-L4 registers only those vertebrae (either protocol; default:
 * the case's us_levels, the vertebrae its ultrasound covers).
 * --sigmas, --rigid-shrink, --gw-shrink, --gw-evaluations, --measure,
 * --patch-mm, --gw-measure and --gw-patch-mm
 * change the rows' settings (defaults: the library's, the levels' shrink
 * factors from the ultrasound's spacing, ShrinkFactorsForSpacing). */
int
RunEvaluateGroupwise(const Arguments & a);
} // namespace spinereg

#endif
