/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkGroupwiseLC2Metric_h
#define itkGroupwiseLC2Metric_h

#include "SpineRegGroupwiseExport.h"
#include "itkLC2Evaluation.h"
#include "itkVertebraBlockMetricBase.h"
#include "itkVertebraCompositingFilter.h"
#include "itkVertebraRigidParameterization.h"

#include <vector>

namespace itk
{
/** \class GroupwiseLC2Metric
 * \brief -LC2 between an ultrasound volume and the simulation of a CT
 * recomposed from per-vertebra rigid blocks (Gill 2009, section 3.2), as a v4
 * metric of the 6 n block parameters.
 *
 * Every evaluation composes the blocks' sub-volumes on the evaluation grid
 * (VertebraCompositingFilter::Composite, only in the rows and row ranges the
 * simulation reads: UltrasoundSimulationKernel::GetRowRange), then runs the
 * ultrasound simulation on that sampled CT (RunOnSampledCT) and computes LC2
 * from its moments (ComputeLC2FromMoments). The evaluation grid is the
 * ultrasound block-averaged by EvaluationShrinkFactor, as in LC2Metric (tau
 * scaled by 1/s). Poses overlapping fewer than MinimumOverlapFraction of the
 * field-of-view voxels return NoOverlapValue.
 *
 * The derivative is by central finite differences (2 x 6 n evaluations);
 * population optimisers (CMA-ES) do not need it. GetValue() is not
 * thread-safe: Clone() per thread (a clone shares the prepared, read-only
 * compositing engine and the ultrasound; it owns a deep copy of the
 * parameterization and its scratch buffers; SetMaximumNumberOfThreads(1) on
 * clones).
 *
 * \ingroup SpineRegGroupwise
 */
class SpineRegGroupwise_EXPORT GroupwiseLC2Metric : public VertebraBlockMetricBase
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(GroupwiseLC2Metric);

  using Self = GroupwiseLC2Metric;
  using Superclass = VertebraBlockMetricBase;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(GroupwiseLC2Metric, VertebraBlockMetricBase);

  using FixedImageType = spinereg::UltrasoundImageType;
  using MovingImageType = spinereg::CTImageType;
  using LabelImageType = spinereg::LabelImageType;
  using MaskImageType = spinereg::UltrasoundMaskImageType;
  using MeasureType = Superclass::MeasureType;
  using DerivativeType = Superclass::DerivativeType;
  using ParametersType = Superclass::ParametersType;
  using NumberOfParametersType = Superclass::NumberOfParametersType;

  /** The ultrasound volume (fixed). */
  itkSetConstObjectMacro(FixedImage, FixedImageType);
  itkGetConstObjectMacro(FixedImage, FixedImageType);
  /** The CT in HU (moving). */
  itkSetConstObjectMacro(MovingImage, MovingImageType);
  itkGetConstObjectMacro(MovingImage, MovingImageType);
  /** The CT's vertebra labels (same grid as the CT). */
  itkSetConstObjectMacro(LabelImage, LabelImageType);
  itkGetConstObjectMacro(LabelImage, LabelImageType);
  /** Optional field-of-view mask on the ultrasound grid. */
  itkSetConstObjectMacro(FixedImageMask, MaskImageType);
  itkGetConstObjectMacro(FixedImageMask, MaskImageType);
  /* The blocks (world -> CT per vertebra), whose parameters are the metric's:
   * SetParameterization() of VertebraBlockMetricBase. */

  /** Probe geometry, beam direction and simulation constants (tau at the
   * ultrasound's own resolution). */
  spineregUltrasoundSimulationSettingsMacro();
  /** Evaluate on a grid this many times coarser than the ultrasound (>= 1). */
  itkSetClampMacro(EvaluationShrinkFactor, unsigned int, 1, 64);
  itkGetConstMacro(EvaluationShrinkFactor, unsigned int);
  /** Poses overlapping fewer than this fraction of the mask voxels get NoOverlapValue. */
  itkSetClampMacro(MinimumOverlapFraction, double, 0.0, 1.0);
  itkGetConstMacro(MinimumOverlapFraction, double);
  /** Bone-interface voxels: f = the mean U over them (true, default; as
   * RegisterUltrasoundRigid does) or f = max U (false, Gill 2009). */
  itkSetMacro(FitBoneInterfaceValue, bool);
  itkGetConstMacro(FitBoneInterfaceValue, bool);
  itkBooleanMacro(FitBoneInterfaceValue);
  /** Patch-wise LC2 (Gill 2009 ch. 3-4; Wein 2013): the fit and LC2 per
   * (2r+1)^3 patch of evaluation voxels, centres every PatchStride voxels,
   * averaged weighted by each patch's standard deviation of U; a patch counts
   * when at least half of it overlaps. The bone-interface value is the global
   * one (FitBoneInterfaceValue). Off by default (global LC2). */
  itkSetMacro(UsePatchLC2, bool);
  itkGetConstMacro(UsePatchLC2, bool);
  itkBooleanMacro(UsePatchLC2);
  /** Intensity-gradient patch LC2 (IntensityGradientPatchLC2; Wein 2008 and
   * 2013, Fuerst 2014) of the composed CT instead of the simulation: in each
   * (2 PatchRadius + 1)^3 patch of evaluation voxels U is fitted on HU and
   * the PatchGradientFeatures, and the patches, fixed by the ultrasound
   * alone, are averaged weighted by their std of U. Off by default; the
   * groupwise registration turns it on (its MeasurePerLevel). */
  itkSetMacro(UseIntensityGradientPatchLC2, bool);
  itkGetConstMacro(UseIntensityGradientPatchLC2, bool);
  itkBooleanMacro(UseIntensityGradientPatchLC2);
  /** The gradient features of the intensity-gradient patches (default MagnitudeAndBeam). */
  itkSetEnumMacro(PatchGradientFeatures, spinereg::IntensityGradientPatchLC2::GradientFeatures);
  itkGetEnumMacro(PatchGradientFeatures, spinereg::IntensityGradientPatchLC2::GradientFeatures);
  /** The depth (mm) of the intensity-gradient patches' bone-echo feature:
   * the beam-facing gradient summed over that depth above each voxel, so a
   * thick echo (pulse length, reverberation) is explained from the bone's
   * surface down (IntensityGradientPatchLC2::SetGradientFeatures). 0: no
   * such feature. Default 0. */
  itkSetClampMacro(PatchEchoDepth, double, 0.0, 100.0);
  itkGetConstMacro(PatchEchoDepth, double);
  /** Intensity-gradient patches: only the patches centred within this
   * margin (mm) of a moving vertebra's label bounding box, at the blocks'
   * poses when Initialize() runs, take part; the rest of the field of view
   * shows soft tissue that does not move with the blocks and would only
   * dilute the measure (and its balance with the springs). <= 0: every
   * patch. Default 5 mm. */
  itkSetMacro(PatchRegionMarginMM, double);
  itkGetConstMacro(PatchRegionMarginMM, double);
  /** Simulation measures: score the whole field of view (LC2Moments::
   * SetFieldOfViewTotals; the voxels the composed CT does not cover are
   * explained by their mean U), so that every pose is scored on the same
   * voxels (default on, as LC2Metric). */
  itkSetMacro(ScoreWholeFieldOfView, bool);
  itkGetConstMacro(ScoreWholeFieldOfView, bool);
  itkBooleanMacro(ScoreWholeFieldOfView);
  /** Patch half-size r in evaluation voxels (default 3: 7^3 patches). */
  itkSetClampMacro(PatchRadius, unsigned int, 1, 32);
  itkGetConstMacro(PatchRadius, unsigned int);
  /** Distance between patch centres in evaluation voxels (0 = PatchRadius). */
  itkSetMacro(PatchStride, unsigned int);
  itkGetConstMacro(PatchStride, unsigned int);
  itkSetMacro(NoOverlapValue, MeasureType);
  itkGetConstMacro(NoOverlapValue, MeasureType);
  /** Compositing: box margin (mm), fill value (HU) and whether it is automatic. */
  itkSetMacro(BoxMarginMM, double);
  itkGetConstMacro(BoxMarginMM, double);
  itkSetMacro(FillValue, double);
  itkGetConstMacro(FillValue, double);
  /** Soft-tissue background pose (world -> CT) for the compositing
   * (VertebraCompositingFilter::SetBackgroundTransform), or null (none). Set before Initialize(). */
  void
  SetBackgroundTransform(const spinereg::RigidTransformType * t)
  {
    m_BackgroundTransform = t;
    this->Modified();
  }
  itkSetMacro(AutomaticFillValue, bool);
  itkGetConstMacro(AutomaticFillValue, bool);
  /** With a background transform: the tissue shell (mm) each block carries
   * (VertebraCompositingFilter::SetTissueShellMM). Set before Initialize(). */
  itkSetMacro(TissueShellMM, double);
  itkGetConstMacro(TissueShellMM, double);
  /** Finite-difference step of the derivative (parameter units). */
  itkSetMacro(FiniteDifferenceStep, double);
  itkGetConstMacro(FiniteDifferenceStep, double);
  /** The one block that moves between evaluations, or -1 (the default:
   * any may). A search of one vertebra's 6 parameters with the others held
   * (a vertebra-wise groupwise level) sets it: with the intensity-gradient
   * patches and a background transform, an evaluation then composes that
   * block onto the composite of the others (made once while they stay
   * where they are) and makes only the patches its box reaches
   * (VertebraCompositingFilter::AddBlock,
   * IntensityGradientPatchLC2::EvaluateChange): the same value, bit for bit,
   * at a fraction of the cost. Otherwise, or when another block has moved
   * since, it costs what an evaluation without it does. */
  void
  SetVaryingBlock(int block);
  itkGetConstMacro(VaryingBlock, int);
  /** Threads per evaluation (0 = default); takes effect at once. */
  void
  SetMaximumNumberOfThreads(unsigned int n);
  itkGetConstMacro(MaximumNumberOfThreads, unsigned int);

  /** Validates the inputs, builds the evaluation grid and the sub-volumes; throws. */
  void
  Initialize() override;

  MeasureType
  GetValue() const override;
  void
  GetDerivative(DerivativeType & derivative) const override;
  void
  GetValueAndDerivative(MeasureType & value, DerivativeType & derivative) const override;

  /** The fit of the last evaluation. */
  const spinereg::LC2Result &
  GetLastResult() const
  {
    return m_LastResult;
  }
  bool
  GetLastEvaluationHadNoOverlap() const
  {
    return m_LastNoOverlap;
  }
  SizeValueType
  GetNumberOfEvaluations() const
  {
    return m_NumberOfEvaluations;
  }
  /** The prepared compositing engine (after Initialize). */
  const VertebraCompositingFilter *
  GetCompositingFilter() const
  {
    return m_Compositor;
  }
  /** The composed CT (HU) on the evaluation grid at the current parameters. */
  spinereg::CTImageType::Pointer
  ComputeComposite() const;

protected:
  GroupwiseLC2Metric();
  ~GroupwiseLC2Metric() override = default;
  LightObject::Pointer
  InternalClone() const override;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  void
  PrepareKernel();
  /** The options of LC2Evaluation::Fit from this metric's settings. */
  spinereg::LC2Evaluation::FitOptions
  GetFitOptions() const;
  /** The evaluation voxels within PatchRegionMarginMM of a block's vertebra box at the current poses. */
  std::vector<unsigned char>
  VertebraNeighbourhood() const;
  /** The blocks' transforms (world -> CT), in block order. */
  std::vector<const spinereg::RigidTransformType *>
  BlockTransforms() const;
  /** Composes the blocks at the current parameters into the scratch CT and
   * its overlap flags, on the kernel's rows. */
  void
  CompositeBlocks() const;
  /** Field-of-view voxels the last composite covers (its overlap flags). */
  SizeValueType
  CountCoveredFieldOfViewVoxels() const;
  /** GetValue() of the intensity-gradient patches with VaryingBlock: from the others' composite. */
  MeasureType
  GetValueOfVaryingBlock() const;

  FixedImageType::ConstPointer                          m_FixedImage;
  MovingImageType::ConstPointer                         m_MovingImage;
  LabelImageType::ConstPointer                          m_LabelImage;
  MaskImageType::ConstPointer                           m_FixedImageMask;
  spinereg::UltrasoundProbeGeometry                     m_ProbeGeometry;
  spinereg::UltrasoundSimulationParameters              m_SimulationParameters;
  unsigned int                                          m_EvaluationShrinkFactor{ 2 };
  double                                                m_MinimumOverlapFraction{ 0.5 };
  MeasureType                                           m_NoOverlapValue{ 1.0 };
  bool                                                  m_FitBoneInterfaceValue{ true };
  bool                                                  m_UsePatchLC2{ false };
  bool                                                  m_UseIntensityGradientPatchLC2{ false };
  double                                                m_PatchEchoDepth{ 0.0 };
  spinereg::IntensityGradientPatchLC2::GradientFeatures m_PatchGradientFeatures{
    spinereg::IntensityGradientPatchLC2::GradientFeatures::MagnitudeAndBeam
  };
  bool                                       m_ScoreWholeFieldOfView{ true };
  double                                     m_PatchRegionMarginMM{ 5.0 };
  unsigned int                               m_PatchRadius{ 3 };
  unsigned int                               m_PatchStride{ 0 };
  double                                     m_BoxMarginMM{ 3.0 };
  double                                     m_TissueShellMM{ 0.0 };
  double                                     m_FillValue{ 20.0 };
  bool                                       m_AutomaticFillValue{ true };
  spinereg::RigidTransformType::ConstPointer m_BackgroundTransform;
  double                                     m_FiniteDifferenceStep{ 0.01 };
  unsigned int                               m_MaximumNumberOfThreads{ 0 };
  int                                        m_VaryingBlock{ -1 };

  bool                               m_Initialized{ false };
  spinereg::LC2Evaluation            m_Evaluation;
  VertebraCompositingFilter::Pointer m_Compositor;
  MultiThreaderBase::Pointer         m_Threader;
  mutable std::vector<float>         m_HU;
  mutable std::vector<unsigned char> m_Overlap;
  mutable spinereg::LC2Result        m_LastResult;
  mutable SizeValueType              m_NumberOfEvaluations{ 0 };
  mutable bool                       m_LastNoOverlap{ false };
  // With VaryingBlock: the composite of the other blocks, its covered field
  // of view, and those blocks' parameters (empty: none made yet).
  mutable std::vector<float>         m_OthersHU;
  mutable std::vector<unsigned char> m_OthersOverlap;
  mutable SizeValueType              m_OthersCovered{ 0 };
  mutable std::vector<double>        m_OthersParameters;
};
} // namespace itk

#endif
