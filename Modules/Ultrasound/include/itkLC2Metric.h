/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkLC2Metric_h
#define itkLC2Metric_h

#include "SpineRegUltrasoundExport.h"
#include "itkLC2Evaluation.h"
#include "itkObjectToObjectMetricBase.h"

#include <memory>
#include <vector>

namespace itk
{
/** \class LC2Metric
 * \brief LC2 between an ultrasound volume and an ultrasound simulation of a
 * CT (Wein 2008; Gill 2009, eq. 3.7-3.8), as an ITK v4 metric to minimise.
 *
 * Fixed image: the ultrasound U (any intensity scale). Moving image: the CT
 * in HU. The moving transform maps ultrasound physical points to CT physical
 * points (p_ct = T(p_us)), so its parameters are the optimised ones.
 *
 * Every evaluation simulates the ultrasound from the CT under the current
 * transform (UltrasoundSimulationKernel: reflection R', mapped CT p, classes),
 * fits alpha, beta, gamma by least squares on the non-occluded, non-bone
 * overlapping voxels (3x3 normal system, guarded against singularity), sets
 * psi = mean U over the occluded voxels and the bone-interface voxels to max U,
 * and returns -LC2 with LC2 = 1 - sum (U - f)^2 / (N Var U) over the N
 * overlapping voxels. Everything is accumulated as moments in one pass.
 *
 * Why ObjectToObjectMetricBase and not ImageToImageMetricv4: the latter is
 * built around independent per-point work (ProcessPoint with a sparse or
 * dense sampler and per-point transform derivatives). LC2's simulation is a
 * recurrence along scan lines (occlusion depends on everything upstream) and
 * its fit is global, so the natural unit of work is the whole volume; the base
 * class gives the v4 optimiser interface (parameters, scales, update) without
 * a per-point pipeline that would be bypassed anyway.
 *
 * Options:
 * - a fixed-image mask (the field of view; non-zero = inside), combined with
 *   the fan of a curvilinear probe;
 * - EvaluationShrinkFactor s: evaluate on a grid s times coarser (the
 *   ultrasound is block-averaged once in Initialize), for multi-resolution;
 *   tau is then scaled by 1/s, since central differences of a step edge fall
 *   by s on a grid s times coarser;
 * - patch-wise LC2 (Wein 2013, Fuerst 2014): per-patch fit over (2r+1)^3
 *   patches centred every PatchStride voxels, weighted by the patch's U std;
 *   the per-patch moments come from separable box filters (running sums), so
 *   the cost does not grow with the patch size.
 *
 * The derivative is by central finite differences (LC2 is not smooth enough
 * for analytic derivatives to help; CMA-ES and (1+1)-ES do not need one).
 *
 * GetValue is not thread-safe (scratch buffers): for a thread pool, Clone()
 * one metric per thread (the clone shares nothing mutable and copies the
 * prepared state; call SetMaximumNumberOfThreads(1) on clones).
 *
 * Bad input throws from Initialize: missing or non-finite images, a mask of
 * another size, a constant ultrasound (Var U = 0), a CT without any bone
 * interface (no gradient >= tau), a zero beam direction, no overlap at the
 * initial pose. During optimisation, a pose with too little overlap (fewer
 * than MinimumOverlapFraction of the mask voxels) returns NoOverlapValue.
 *
 * \ingroup SpineRegUltrasound */
class SpineRegUltrasound_EXPORT LC2Metric : public ObjectToObjectMetricBase
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(LC2Metric);

  using Self = LC2Metric;
  using Superclass = ObjectToObjectMetricBase;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(LC2Metric, ObjectToObjectMetricBase);

  using FixedImageType = spinereg::UltrasoundImageType;
  using MovingImageType = spinereg::CTImageType;
  using MaskImageType = spinereg::UltrasoundMaskImageType;
  using TransformType = Transform<double, 3, 3>;
  using ProbeGeometryType = spinereg::UltrasoundProbeGeometry;
  using SimulationParametersType = spinereg::UltrasoundSimulationParameters;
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
  /** Optional mask on the ultrasound grid (same size, origin, spacing, direction). */
  itkSetConstObjectMacro(FixedImageMask, MaskImageType);
  itkGetConstObjectMacro(FixedImageMask, MaskImageType);
  /** Ultrasound -> CT transform; its parameters are the metric's parameters. */
  itkSetObjectMacro(MovingTransform, TransformType);
  itkGetModifiableObjectMacro(MovingTransform, TransformType);

  /** Probe geometry, beam direction and simulation constants (tau at the
   * ultrasound's own resolution). */
  spineregUltrasoundSimulationSettingsMacro();

  /** Evaluate on a grid this many times coarser than the ultrasound (>= 1). */
  itkSetClampMacro(EvaluationShrinkFactor, unsigned int, 1, 64);
  itkGetConstMacro(EvaluationShrinkFactor, unsigned int);
  /** Patch-wise LC2 instead of the global one. */
  itkSetMacro(UsePatchLC2, bool);
  itkGetConstMacro(UsePatchLC2, bool);
  itkBooleanMacro(UsePatchLC2);
  /** Patch-wise LC2 of the CT's intensity and gradient (Wein 2008 / 2013,
   * Fuerst 2014; spinereg::IntensityGradientPatchLC2): no simulation; each
   * patch fits U as alpha HU + beta |grad HU| (+ delta times the gradient
   * along the beam, see PatchGradientFeatures) + gamma. Takes precedence over
   * UsePatchLC2. Uses PatchRadius and PatchStride. */
  itkSetMacro(UseIntensityGradientPatchLC2, bool);
  itkGetConstMacro(UseIntensityGradientPatchLC2, bool);
  itkBooleanMacro(UseIntensityGradientPatchLC2);
  /** What accompanies HU in the intensity-gradient patches (default
   * Magnitude; the beam is the linear probe's direction, or the fan's axis). */
  using GradientFeaturesType = spinereg::IntensityGradientPatchLC2::GradientFeatures;
  itkSetEnumMacro(PatchGradientFeatures, GradientFeaturesType);
  itkGetEnumMacro(PatchGradientFeatures, GradientFeaturesType);
  /** The depth (mm) of the intensity-gradient patches' bone-echo feature:
   * the beam-facing gradient summed over that depth above each voxel, so a
   * thick echo (pulse length, reverberation) is explained from the bone's
   * surface down (IntensityGradientPatchLC2::SetGradientFeatures). 0: no
   * such feature. Default 0. */
  itkSetClampMacro(PatchEchoDepth, double, 0.0, 100.0);
  itkGetConstMacro(PatchEchoDepth, double);
  /** Patch half-size r: patches of (2r+1)^3 evaluation voxels (3 -> 7^3). */
  itkSetClampMacro(PatchRadius, unsigned int, 1, 32);
  itkGetConstMacro(PatchRadius, unsigned int);
  /** Distance between patch centres in evaluation voxels (0 = PatchRadius). */
  itkSetMacro(PatchStride, unsigned int);
  itkGetConstMacro(PatchStride, unsigned int);
  /** Poses overlapping fewer than this fraction of the mask voxels get NoOverlapValue. */
  itkSetClampMacro(MinimumOverlapFraction, double, 0.0, 1.0);
  itkGetConstMacro(MinimumOverlapFraction, double);
  /** Bone-interface voxels: f = max U (Gill 2009; default, false) or f = the
   * mean U over the bone-interface voxels (true: fitted by least squares like
   * psi, so that an interface simulated where the ultrasound is dark costs
   * its variance, not (max U - U)^2). */
  itkSetMacro(FitBoneInterfaceValue, bool);
  itkGetConstMacro(FitBoneInterfaceValue, bool);
  itkBooleanMacro(FitBoneInterfaceValue);
  /** Score the whole field of view (default): voxels of the field of view
   * that the CT does not cover at the current pose are explained by one
   * constant (their mean U) instead of being left out, so that LC2 is always
   * a fit over the same voxels (LC2Moments::SetFieldOfViewTotals). Off: LC2
   * over the overlapping voxels only (the earlier behaviour), which rewards
   * poses that move the hardest part of the field of view off the CT. */
  itkSetMacro(ScoreWholeFieldOfView, bool);
  itkGetConstMacro(ScoreWholeFieldOfView, bool);
  itkBooleanMacro(ScoreWholeFieldOfView);
  /** Value returned for poses without enough overlap (LC2 = -NoOverlapValue). */
  itkSetMacro(NoOverlapValue, MeasureType);
  itkGetConstMacro(NoOverlapValue, MeasureType);
  /** Finite-difference step for the derivative, per parameter (transform units);
   * empty = FiniteDifferenceStep for every parameter. */
  itkSetMacro(FiniteDifferenceStep, double);
  itkGetConstMacro(FiniteDifferenceStep, double);
  void
  SetParameterSteps(const std::vector<double> & steps)
  {
    m_ParameterSteps = steps;
    this->Modified();
  }
  /** Threads used by one evaluation (0 = the global default); takes effect at once. */
  void
  SetMaximumNumberOfThreads(unsigned int n);
  itkGetConstMacro(MaximumNumberOfThreads, unsigned int);

  /** Validates the inputs, builds the evaluation grid; throws on bad input. */
  void
  Initialize() override;

  MeasureType
  GetValue() const override;
  void
  GetDerivative(DerivativeType & derivative) const override;
  void
  GetValueAndDerivative(MeasureType & value, DerivativeType & derivative) const override;

  NumberOfParametersType
  GetNumberOfParameters() const override;
  NumberOfParametersType
  GetNumberOfLocalParameters() const override;
  void
  SetParameters(ParametersType & params) override;
  const ParametersType &
  GetParameters() const override;
  bool
  HasLocalSupport() const override
  {
    return false;
  }
  void
  UpdateTransformParameters(const DerivativeType & derivative, ParametersValueType factor = 1.0) override;

  /** The fit of the last evaluation (global LC2; for patch-wise, the global fit is
   * still reported and LC2 holds the patch-weighted value). */
  const spinereg::LC2Result &
  GetLastResult() const
  {
    return m_LastResult;
  }
  /** Number of GetValue calls so far (finite differences count too). */
  SizeValueType
  GetNumberOfEvaluations() const
  {
    return m_NumberOfEvaluations;
  }
  /** True if the last evaluation had too little overlap. */
  bool
  GetLastEvaluationHadNoOverlap() const
  {
    return m_LastNoOverlap;
  }
  /** The Ultrasound max used for bone-interface voxels. */
  double
  GetUltrasoundMaximum() const
  {
    return m_Evaluation.GetGrid().UMax;
  }
  /** The evaluation grid as an image (no buffer) and U block-averaged onto it. */
  FixedImageType::Pointer
  GetEvaluationUltrasound() const;
  /** The simulation f at the current pose on the evaluation grid (after an evaluation). */
  FixedImageType::Pointer
  ComputeSimulatedUltrasound() const;

protected:
  LC2Metric();
  ~LC2Metric() override = default;
  LightObject::Pointer
  InternalClone() const override;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  void
  CopySettingsTo(Self * other) const;
  /** The options of LC2Evaluation::Fit from this metric's settings. */
  spinereg::LC2Evaluation::FitOptions
  GetFitOptions() const;

  FixedImageType::ConstPointer  m_FixedImage;
  MovingImageType::ConstPointer m_MovingImage;
  MaskImageType::ConstPointer   m_FixedImageMask;
  TransformType::Pointer        m_MovingTransform;
  ProbeGeometryType             m_ProbeGeometry;
  SimulationParametersType      m_SimulationParameters;
  unsigned int                  m_EvaluationShrinkFactor{ 1 };
  bool                          m_UsePatchLC2{ false };
  bool                          m_UseIntensityGradientPatchLC2{ false };
  GradientFeaturesType          m_PatchGradientFeatures{ GradientFeaturesType::Magnitude };
  double                        m_PatchEchoDepth{ 0.0 };
  unsigned int                  m_PatchRadius{ 3 };
  unsigned int                  m_PatchStride{ 0 };
  double                        m_MinimumOverlapFraction{ 0.05 };
  bool                          m_FitBoneInterfaceValue{ false };
  bool                          m_ScoreWholeFieldOfView{ true };
  MeasureType                   m_NoOverlapValue{ 1.0 };
  double                        m_FiniteDifferenceStep{ 0.01 };
  std::vector<double>           m_ParameterSteps;
  unsigned int                  m_MaximumNumberOfThreads{ 0 };

  // Prepared state.
  bool                        m_Initialized{ false };
  spinereg::LC2Evaluation     m_Evaluation;
  MultiThreaderBase::Pointer  m_Threader;
  mutable spinereg::LC2Result m_LastResult;
  mutable SizeValueType       m_NumberOfEvaluations{ 0 };
  mutable bool                m_LastNoOverlap{ false };
};
} // namespace itk

#endif
