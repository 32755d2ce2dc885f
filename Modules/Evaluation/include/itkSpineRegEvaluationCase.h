/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegEvaluationCase_h
#define itkSpineRegEvaluationCase_h

#include "SpineRegEvaluationExport.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegTypes.h"
#include "itkVector.h"

#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** A phantom case directory as the evaluation protocols read it: the CT,
 * its label map (checked to match), the truth and the vertebrae's label
 * information (box corners, centroids). */
struct EvaluationCase
{
  CTImageType::Pointer    CT;
  LabelImageType::Pointer Labels;
  CaseTruth               Truth;
  std::vector<LabelInfo>  Info;
};

/** Reads DIR/ct.nii.gz, DIR/labels.nii.gz and the truth; throws an
 * ExceptionObject naming what is missing, mismatched or empty. */
SpineRegEvaluation_EXPORT EvaluationCase
LoadEvaluationCase(const std::string & dir);

/** The linear probe's beam direction of a case directory (DIR/us.json's
 * "beam_direction"); throws an ExceptionObject naming the file if it is
 * missing or malformed. */
SpineRegEvaluation_EXPORT Vector<double, 3>
                          ReadCaseBeamDirection(const std::string & dir);

/** The labels of the vertebrae a case's ultrasound covers (the range of its
 * us_levels, CaseTruth::ScoredLabels) are kept, every other label becomes 0
 * (unlabelled tissue), as `spinereg evaluate groupwise` registers such a
 * case; nothing changes when the case has no us_levels. */
SpineRegEvaluation_EXPORT void
KeepScoredLevelsLabelled(LabelImageType * labels, const CaseTruth & truth);

/** The true pose a vertebra's errors are measured against: its own pose in
 * the truth when the case has one, the global pose otherwise (label 0 or a
 * label without one). */
SpineRegEvaluation_EXPORT const RigidTransformType *
TruePose(const EvaluationCase & c, int label);

/** The rotation centre of the random offsets, in CT space: the mean of the
 * centroids of the vertebrae in `levels` (every vertebra when empty). */
SpineRegEvaluation_EXPORT Point<double, 3>
                          RegionCentre(const EvaluationCase & c, const std::vector<int> & levels);

/** The protocol's TRE (mm) of each vertebra in `levels` (every one when
 * empty), in label order: the RMS over the 8 corners of its bounding box,
 * placed in the world by its true pose (TruePose), of the estimate's error. */
SpineRegEvaluation_EXPORT std::vector<double>
VertebraTREs(const EvaluationCase & c, const RigidTransformType * estimate, const std::vector<int> & levels);

/** The physical points (CT space) of the voxels of one label, every
 * stride-th voxel in raster order (stride 1 = all). Throws on an empty label. */
SpineRegEvaluation_EXPORT std::vector<Point<double, 3>>
                          LabelVoxelPoints(const LabelImageType * labels, int label, unsigned int stride = 1);

/** A vertebra's voxel points for its mTRE: every voxel, or every k-th one
 * when it has more than 20000 (k = count / 20000 + 1). */
SpineRegEvaluation_EXPORT std::vector<Point<double, 3>>
                          VertebraVoxelSample(const EvaluationCase & c, int label);

/** mTRE: the mean target registration error (mm) over CT-space points: each
 * point p is placed in the world by the truth (w = truth^-1(p)) and mapped
 * back by the estimate; the error is |estimate(w) - p|. Both are world-to-CT
 * transforms. Throws on a null transform or an empty point list. */
SpineRegEvaluation_EXPORT double
MeanTargetRegistrationError(const RigidTransformType *            estimate,
                            const RigidTransformType *            truth,
                            const std::vector<Point<double, 3>> & ctPoints);

} // namespace spinereg
} // namespace itk

#endif
