/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegCaseTruth_h
#define itkSpineRegCaseTruth_h

#include "SpineRegCoreExport.h"
#include "itkSpineRegTypes.h"

#include <map>
#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** Ground truth of a synthetic case (DIR/truth.json).
 *
 * Every transform maps an intraoperative world point to CT physical space
 * (p_ct = T(p_world)), the convention of every registration result. `Global`
 * is the pose of the whole spine; `Vertebrae[label]` the pose of one vertebra
 * (equal to Global when the case has no per-vertebra perturbation).
 *
 * File layout (one object per transform, all lengths in mm, angles in rad):
 * \code
 * { "format": "spinereg-truth-1",
 *   "global": {"center": [..3], "angles_rad": [ax, ay, az], "translation": [..3],
 *              "matrix": [..9 row-major], "offset": [..3]},
 *   "vertebrae": {"20": {...same...}, "21": {...}},
 *   "names": {"20": "L1", ...},
 *   "info": { free-form description of how the case was made } }
 * \endcode
 * The matrix/offset pair is redundant with centre/angles/translation and is
 * there for readers that do not know ITK's Euler angle order (ZXY). */
struct CaseTruth
{
  RigidTransformType::Pointer                Global;
  std::map<int, RigidTransformType::Pointer> Vertebrae;
  /** Free-form JSON object (as text) stored under "info"; "{}" if none. */
  std::string InfoJSON{ "{}" };
  /** The vertebrae an image of the case covers and that are scored (labels);
   * empty = every labelled vertebra. ReadCaseTruthDirectory fills it from a
   * truth.json's "us_levels" when there is one. */
  std::vector<int> ScoredLabels;
};

SpineRegCore_EXPORT void
WriteCaseTruth(const std::string & fileName, const CaseTruth & truth);

/** Throws an ExceptionObject naming the file and key on any problem. */
SpineRegCore_EXPORT CaseTruth
ReadCaseTruth(const std::string & fileName);

/** The truth of a case directory in the contract layout, whoever made it:
 * DIR/truth.json when it is ours (format spinereg-truth-1, ReadCaseTruth);
 * otherwise the portable ITK transform files DIR/truth_rigid.tfm (Global)
 * and DIR/truth_vertebra_<label>.tfm (Vertebrae[label]), with ScoredLabels
 * from a truth.json's "us_levels" array when present. Throws an
 * ExceptionObject naming the directory when neither form is there. */
SpineRegCore_EXPORT CaseTruth
ReadCaseTruthDirectory(const std::string & directory);

} // namespace spinereg
} // namespace itk

#endif
