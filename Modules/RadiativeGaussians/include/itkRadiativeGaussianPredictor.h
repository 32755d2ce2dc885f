/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkRadiativeGaussianPredictor_h
#define itkRadiativeGaussianPredictor_h

#include "SpineRegRadiativeGaussiansExport.h"
#include "itkObject.h"
#include "itkObjectFactory.h"
#include "itkRadiativeGaussianSet.h"
#include "itkSpineRegProgress.h"
#include "itkSpineRegTypes.h"
#include "itkXRayViewGeometry.h"

#include <string>
#include <vector>

namespace itk
{
/** \class RadiativeGaussianPredictor
 * \brief The seam: biplanar (or more) X-rays and their views in, a Gaussian set in world coordinates out.
 *
 * The paper's learned reconstruction network (RecM) fits here; this module
 * provides PriorRefinementGaussianPredictor, a patient-specific optimisation.
 * X-ray images are line-integral images of their view's size (a "raw" view's
 * image is converted with I0 = its maximum).
 * \ingroup SpineRegRadiativeGaussians
 */
class SpineRegRadiativeGaussians_EXPORT RadiativeGaussianPredictor : public Object
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(RadiativeGaussianPredictor);
  using Self = RadiativeGaussianPredictor;
  using Superclass = Object;
  using Pointer = SmartPointer<Self>;
  using ImageType = spinereg::ProjectionImageType;
  using ImageListType = std::vector<ImageType::ConstPointer>;
  using ViewListType = std::vector<XRayViewGeometry>;
  itkTypeMacro(RadiativeGaussianPredictor, Object);

  /** Reconstructs the Gaussians (world coordinates) from the images.
   * \param xrays one image per view.
   * \param views the views (same order). */
  virtual RadiativeGaussianSet
  Predict(const ImageListType & xrays, const ViewListType & views) = 0;

protected:
  RadiativeGaussianPredictor() = default;
  ~RadiativeGaussianPredictor() override = default;
};

/** Options of PriorRefinementGaussianPredictor. */
struct PriorRefinementOptions
{
  /** Downsample the X-rays (block average) to about this pixel size on the detector (mm). */
  double TargetPixelMM{ 2.4 };
  /** The region of interest: the prior's 3-sigma box grown by this (mm), projected. */
  double RoiMarginMM{ 15.0 };
  /** Stage 1, rigid: Adam iterations on the set's pose (analytic pose gradient). */
  unsigned int PoseIterations{ 50 };
  /** Stage 1 similarity per view, inside the region of interest:
   * "gradient" (gradient correlation: the mean of the NCCs of the horizontal
   * and of the vertical pixel differences of render and X-ray; blind to any
   * smooth background and to gain) or "intensity" (NCC after projecting out
   * the quadratic polynomials of the pixel coordinates). */
  std::string PoseMeasure{ "gradient" };
  /** Its step sizes: rotation (rad) and translation (mm). */
  double PoseRateRotation{ 0.02 };
  double PoseRateTranslation{ 1.0 };
  /** Isotropic blur (mm) added to every Gaussian for the first 40% of stage 1 (wider capture). */
  double PoseBlurMM{ 2.0 };
  /** Those blurred iterations render on a detector this many times coarser
   * than TargetPixelMM (1 = the same detector). */
  unsigned int PoseCoarseFactor{ 2 };
  /** Extra starts of stage 1 (with two or more views): the initial pose rotated
   * by +-this (degrees) about the axis the views see worst (normal to the
   * first two views' central rays; a vertebra's axial rotation in AP + lateral
   * views). 0 = the initial pose only. */
  double PoseStartRotationDegrees{ 10.0 };
  /** Further extra starts of stage 1: the initial pose moved by +-this (mm)
   * along each world axis (6 starts; 0 = none). */
  double PoseStartTranslationMM{ 8.0 };
  /** Each start runs this many stage-1 iterations; the one with the lowest
   * loss then goes on (its iterations count in PoseIterations). */
  unsigned int PoseStartIterations{ 20 };
  /** Rounds of stage 1: the first from the initial pose with every start;
   * round r (r >= 2) from the best pose so far with only the starts rotated
   * by +-r PoseStartRotationDegrees, kept only when its final loss is lower
   * (1 = one round). */
  unsigned int PoseRounds{ 2 };
  /** Stage 2: iterations refining every Gaussian parameter (0 skips it). */
  unsigned int RefineIterations{ 10 };
  /** Stage 2 loss weights: (1 - w) L1 + w D-SSIM per view, TV on the voxelized
   * density, prior pull. On X-rays that show more than the vertebra (a real
   * patient's, independent simulator) a pull of 0.05 let the image terms
   * distort the reconstruction (SSIM to the true vertebra 0.87, 3D/3D 0.6 mm
   * from a 0.17 mm rigid stage); 0.5 kept it (0.93, 0.19 mm). */
  double SSIMWeight{ 0.2 };
  double TVWeight{ 0.01 };
  double PriorWeight{ 0.5 };
  /** Voxel size of the TV grid (mm). */
  double TVGridSpacing{ 2.0 };
  /** Stage 2 Adam step sizes (density, centre mm, quaternion, log-scale). */
  double RefineRateDensity{ 0.0005 };
  double RefineRateCenter{ 0.1 };
  double RefineRateQuaternion{ 0.01 };
  double RefineRateLogScale{ 0.02 };
  double CutoffSigma{ 3.0 };
  /** Called after each iteration (stage, renders or evaluations, best loss,
   * time); empty for none. RegisterGaussian() sets it from its own Progress. */
  spinereg::RegistrationProgressCallback Progress;
};

/** \class PriorRefinementGaussianPredictor
 * \brief Reconstruction by refining a CT-fitted prior against the X-rays.
 *
 * The prior (a Gaussian set in CT coordinates, FitRadiativeGaussianPrior) is
 * placed at the initial pose (the inverse of the initial world-to-CT transform).
 * Stage 1 moves it rigidly: Adam on the 6 pose parameters, loss = mean over
 * views of 1 - the similarity of render and X-ray inside the region of
 * interest, with the projector's analytic pose gradient. The similarity
 * (PoseMeasure) is by default the gradient correlation: the X-rays show far
 * more than the vertebra (its neighbours, bowel gas, anatomy outside the CT)
 * and only the vertebra's edges are common to both; the alternative is the NCC
 * after projecting out the quadratic polynomials of the pixel coordinates
 * (enough for a smooth background only). The first 40% of the iterations use
 * Gaussians blurred by PoseBlurMM on a coarser detector. It starts from the
 * initial pose, from it rotated by +-PoseStartRotationDegrees about the axis
 * normal to both views' rays (two or more views) and moved by
 * +-PoseStartTranslationMM along each axis, runs PoseStartIterations
 * iterations from each and goes on from the best; further rounds
 * (PoseRounds) retry wider rotations from the result.
 * Stage 2 refines every parameter of every Gaussian against each X-ray mapped
 * into the render's units by a least-squares gain and quadratic background: (1 - w) L1 + w (1 -
 * SSIM) per view, + TV of the voxelized density, + a quadratic pull towards
 * the posed prior (PriorWeight; the X-ray's other anatomy enters the image
 * terms, so the pull must dominate). Deterministic.
 * \ingroup SpineRegRadiativeGaussians
 */
class SpineRegRadiativeGaussians_EXPORT PriorRefinementGaussianPredictor : public RadiativeGaussianPredictor
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(PriorRefinementGaussianPredictor);
  using Self = PriorRefinementGaussianPredictor;
  using Superclass = RadiativeGaussianPredictor;
  using Pointer = SmartPointer<Self>;
  using TransformType = spinereg::RigidTransformType;
  itkNewMacro(Self);
  itkTypeMacro(PriorRefinementGaussianPredictor, RadiativeGaussianPredictor);

  /** The prior, in CT coordinates. */
  void
  SetPrior(const RadiativeGaussianSet & prior);
  /** World-to-CT initial transform (null = identity). */
  void
  SetInitialTransform(const TransformType * worldToCT);
  void
  SetOptions(const PriorRefinementOptions & options)
  {
    m_Options = options;
    this->Modified();
  }
  const PriorRefinementOptions &
  GetOptions() const
  {
    return m_Options;
  }

  RadiativeGaussianSet
  Predict(const ImageListType & xrays, const ViewListType & views) override;

  /** World-to-CT transform estimated by stage 1 (valid after Predict). */
  TransformType::Pointer
  GetEstimatedTransform() const;
  /** Stage 1 loss (mean 1 - NCC) before and after, and projector calls made. */
  itkGetConstMacro(InitialLoss, double);
  itkGetConstMacro(FinalPoseLoss, double);
  itkGetConstMacro(FinalRefineLoss, double);
  itkGetConstMacro(NumberOfEvaluations, unsigned int);
  /** Mean SSIM of the final renders against the (gain/offset-mapped) X-rays in the ROI. */
  itkGetConstMacro(FinalProjectionSSIM, double);
  /** Convergence (valid after Predict): after each iteration, the projector
   * renders so far and the best loss so far of its level. Levels (each its
   * own measure; the best value restarts at each): stage 1 blurred/coarse,
   * stage 1 fine, stage 2. GetHistoryLevelStarts(): index of each level's
   * first entry (a level without iterations has none). */
  const std::vector<std::pair<SizeValueType, double>> &
  GetHistory() const
  {
    return m_History;
  }
  const std::vector<size_t> &
  GetHistoryLevelStarts() const
  {
    return m_HistoryLevelStarts;
  }

protected:
  PriorRefinementGaussianPredictor() = default;
  ~PriorRefinementGaussianPredictor() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  RadiativeGaussianSet                          m_Prior;
  TransformType::Pointer                        m_Initial;
  TransformType::Pointer                        m_Pose; // set (CT) to world
  PriorRefinementOptions                        m_Options;
  double                                        m_InitialLoss{ 0.0 };
  double                                        m_FinalPoseLoss{ 0.0 };
  double                                        m_FinalRefineLoss{ 0.0 };
  double                                        m_FinalProjectionSSIM{ 0.0 };
  unsigned int                                  m_NumberOfEvaluations{ 0 };
  std::vector<std::pair<SizeValueType, double>> m_History;
  std::vector<size_t>                           m_HistoryLevelStarts;
};

/** A view and its image block-averaged by an integer factor (pixel centres
 * at the mean of their block's centres). */
SpineRegRadiativeGaussians_EXPORT XRayViewGeometry
                                  CoarsenView(const XRayViewGeometry & view, unsigned int factor);
SpineRegRadiativeGaussians_EXPORT spinereg::ProjectionImageType::Pointer
                                  CoarsenProjection(const spinereg::ProjectionImageType * image, unsigned int factor);

} // namespace itk

#endif
