/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkLC2Evaluation_h
#define itkLC2Evaluation_h

#include "SpineRegUltrasoundExport.h"
#include "itkLC2Moments.h"
#include "itkPatchLC2.h"
#include "itkUltrasoundSimulationKernel.h"

#include <ostream>
#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** \brief What LC2Metric and GroupwiseLC2Metric share once the inputs are
 * validated: the ultrasound on the evaluation grid, the simulation kernel on
 * that grid, the field-of-view totals, the intensity-gradient patches, and
 * the local fit that turns one simulation's moments (or one sampling of the
 * CT) into LC2.
 *
 * The metrics differ only in how the CT reaches the grid (one transform, or
 * vertebra blocks composited first); scoring in one place keeps both metrics
 * scoring a pose the same way. Not thread-safe (scratch buffers): one per
 * metric clone.
 * \ingroup SpineRegUltrasound */
class SpineRegUltrasound_EXPORT LC2Evaluation
{
public:
  // The kernel keeps a pointer to the grid's mask: a copy would point into
  // the original. Clones take the state with CopyPreparedState instead.
  LC2Evaluation() = default;
  LC2Evaluation(const LC2Evaluation &) = delete;
  LC2Evaluation &
  operator=(const LC2Evaluation &) = delete;

  /** The metric settings the fit reads (same names as the metrics' options). */
  struct FitOptions
  {
    double MinimumOverlapFraction{ 0.05 };
    bool   FitBoneInterfaceValue{ false };
    bool   ScoreWholeFieldOfView{ true };
    bool   UsePatchLC2{ false };
    /** Patch-wise LC2's bone-interface value: the global fit's (true, as
     * GroupwiseLC2Metric) or max U (false, as LC2Metric). */
    bool         PatchUsesFittedBoneValue{ false };
    unsigned int PatchRadius{ 3 };
    unsigned int PatchStride{ 0 };
    /** UltrasoundSimulationParameters::MappedCTOffset (patch-wise LC2's shift of p). */
    double MappedCTOffset{ 0.0 };
  };

  /** Checks the ultrasound (finite, fully buffered), its mask (same grid)
   * and the probe, and builds the evaluation grid (MakeLC2EvaluationGrid);
   * throws an ExceptionObject whose message starts with `what`. */
  void
  SetUltrasound(const UltrasoundImageType *     us,
                const UltrasoundMaskImageType * mask,
                const UltrasoundProbeGeometry & probe,
                unsigned int                    shrink,
                const std::string &             what);

  /** Prepares a fresh kernel on the grid: the CT, the probe, the simulation
   * constants with tau scaled by 1/shrink, the grid's mask and the threader.
   * \param direction the ultrasound's direction (the grid's) */
  void
  PrepareKernel(const CTImageType *                    ct,
                const ImageBase<3>::DirectionType &    direction,
                const UltrasoundProbeGeometry &        probe,
                const UltrasoundSimulationParameters & parameters,
                unsigned int                           shrink,
                MultiThreaderBase *                    threader);

  /** Stores U's totals over the field of view (after PrepareKernel). */
  void
  ComputeFieldOfViewTotals();

  /** Makes `mom` score the whole field of view: LC2Moments::SetFieldOfViewTotals with U's totals. */
  void
  SetFieldOfViewTotals(LC2Moments & mom) const
  {
    mom.SetFieldOfViewTotals(m_FieldOfViewN, m_FieldOfViewSU, m_FieldOfViewSUU);
  }

  /** Prepares the intensity-gradient patches on the grid (after
   * PrepareKernel); the beam is the probe's central beam direction, and
   * echoDepth (mm, 0: none) the depth of their bone-echo feature
   * (IntensityGradientPatchLC2::SetGradientFeatures). */
  void
  PrepareIntensityGradientPatches(unsigned int                                radius,
                                  unsigned int                                stride,
                                  IntensityGradientPatchLC2::GradientFeatures features,
                                  const UltrasoundProbeGeometry &             probe,
                                  double                                      echoDepth);

  /** Takes another evaluation's grid, totals and patches (a metric clone);
   * PrepareKernel must follow. */
  void
  CopyPreparedState(const LC2Evaluation & other);

  /** The smallest overlap (voxels) a pose may have: max(1, fraction x mask voxels). */
  double
  GetMinimumOverlap(double fraction) const;

  /** The bone-interface value: mean U over the bone-interface voxels (when
   * fitted and there are some) or max U. */
  double
  GetBoneValue(const LC2Moments & m, bool fitBoneInterfaceValue) const;

  /** The buffers for a simulation's R', p and classes: sized for the grid
   * when patch-wise LC2 needs them, all null otherwise. */
  struct SimulationBuffers
  {
    float *         R{ nullptr };
    float *         P{ nullptr };
    unsigned char * Labels{ nullptr };
  };
  SimulationBuffers
  GetSimulationBuffers(bool usePatchLC2) const;

  /** The local fit of one simulation (whose buffers, for patch-wise LC2,
   * are GetSimulationBuffers(true)): too little overlap, or a singular fit,
   * sets noOverlap; otherwise LC2 of the fit, patch-weighted with
   * UsePatchLC2. `mom` receives the field-of-view totals when scored so. */
  LC2Result
  Fit(LC2Moments & mom, const FitOptions & options, MultiThreaderBase * threader, bool & noOverlap) const;

  /** Intensity-gradient patch LC2 of the CT sampled on the grid (HU), of
   * which `covered` field-of-view voxels overlap the CT; with `changed`, of
   * a CT that differs from the patches' base only inside that box
   * (IntensityGradientPatchLC2::EvaluateChange). */
  LC2Result
  FitIntensityGradientPatches(const float *       hu,
                              double              covered,
                              double              minimumOverlapFraction,
                              MultiThreaderBase * threader,
                              bool &              noOverlap,
                              const long *        changed = nullptr) const;

  /** The ultrasound on the evaluation grid (after SetUltrasound). */
  const LC2EvaluationGrid &
  GetGrid() const
  {
    return m_Grid;
  }
  /** The grid size as the patch code's long[3]. */
  void
  GetGridSize(long n[3]) const;
  /** The kernel on the grid (after PrepareKernel); a metric runs it from its
   * const GetValue, hence mutable. */
  UltrasoundSimulationKernel &
  GetKernel() const
  {
    return m_Kernel;
  }
  /** The intensity-gradient patches (after PrepareIntensityGradientPatches). */
  IntensityGradientPatchLC2 &
  GetIntensityGradientPatches()
  {
    return m_IntensityGradientPatches;
  }
  const IntensityGradientPatchLC2 &
  GetIntensityGradientPatches() const
  {
    return m_IntensityGradientPatches;
  }

private:
  LC2EvaluationGrid                  m_Grid;
  double                             m_FieldOfViewN{ 0.0 };
  double                             m_FieldOfViewSU{ 0.0 };
  double                             m_FieldOfViewSUU{ 0.0 };
  mutable UltrasoundSimulationKernel m_Kernel;
  IntensityGradientPatchLC2          m_IntensityGradientPatches;
  mutable std::vector<float>         m_BufR, m_BufP, m_Channels;
  mutable std::vector<unsigned char> m_BufLabel;
};

/** The options of LC2Evaluation::Fit from an LC2 metric's getters
 * (LC2Metric, GroupwiseLC2Metric). */
template <typename TMetric>
LC2Evaluation::FitOptions
MakeLC2FitOptions(const TMetric & m, bool patchUsesFittedBoneValue)
{
  LC2Evaluation::FitOptions o;
  o.MinimumOverlapFraction = m.GetMinimumOverlapFraction();
  o.FitBoneInterfaceValue = m.GetFitBoneInterfaceValue();
  o.ScoreWholeFieldOfView = m.GetScoreWholeFieldOfView();
  o.UsePatchLC2 = m.GetUsePatchLC2();
  o.PatchUsesFittedBoneValue = patchUsesFittedBoneValue;
  o.PatchRadius = m.GetPatchRadius();
  o.PatchStride = m.GetPatchStride();
  o.MappedCTOffset = m.GetSimulationParameters().MappedCTOffset;
  return o;
}

/** Copies the inputs and settings the LC2 metrics have in common (for Clone). */
template <typename TMetric>
void
CopyLC2Settings(const TMetric & from, TMetric & to)
{
  to.SetFixedImage(from.GetFixedImage());
  to.SetMovingImage(from.GetMovingImage());
  to.SetFixedImageMask(from.GetFixedImageMask());
  to.SetProbeGeometry(from.GetProbeGeometry());
  to.SetSimulationParameters(from.GetSimulationParameters());
  to.SetEvaluationShrinkFactor(from.GetEvaluationShrinkFactor());
  to.SetUsePatchLC2(from.GetUsePatchLC2());
  to.SetUseIntensityGradientPatchLC2(from.GetUseIntensityGradientPatchLC2());
  to.SetPatchGradientFeatures(from.GetPatchGradientFeatures());
  to.SetPatchEchoDepth(from.GetPatchEchoDepth());
  to.SetPatchRadius(from.GetPatchRadius());
  to.SetPatchStride(from.GetPatchStride());
  to.SetMinimumOverlapFraction(from.GetMinimumOverlapFraction());
  to.SetFitBoneInterfaceValue(from.GetFitBoneInterfaceValue());
  to.SetScoreWholeFieldOfView(from.GetScoreWholeFieldOfView());
  to.SetNoOverlapValue(from.GetNoOverlapValue());
  to.SetFiniteDifferenceStep(from.GetFiniteDifferenceStep());
  to.SetMaximumNumberOfThreads(from.GetMaximumNumberOfThreads());
}

/** Prints the inputs and settings the LC2 metrics have in common (for PrintSelf). */
template <typename TMetric>
void
PrintLC2Settings(const TMetric & m, std::ostream & os, Indent indent)
{
  os << indent << "FixedImage: " << m.GetFixedImage() << std::endl;
  os << indent << "MovingImage: " << m.GetMovingImage() << std::endl;
  os << indent << "FixedImageMask: " << m.GetFixedImageMask() << std::endl;
  os << indent << "EvaluationShrinkFactor: " << m.GetEvaluationShrinkFactor() << std::endl;
  os << indent << "UsePatchLC2: " << m.GetUsePatchLC2() << std::endl;
  os << indent << "UseIntensityGradientPatchLC2: " << m.GetUseIntensityGradientPatchLC2() << std::endl;
  os << indent << "PatchGradientFeatures: " << static_cast<int>(m.GetPatchGradientFeatures()) << std::endl;
  os << indent << "PatchEchoDepth: " << m.GetPatchEchoDepth() << std::endl;
  os << indent << "ScoreWholeFieldOfView: " << m.GetScoreWholeFieldOfView() << std::endl;
  os << indent << "PatchRadius: " << m.GetPatchRadius() << std::endl;
  os << indent << "PatchStride: " << m.GetPatchStride() << std::endl;
  os << indent << "MinimumOverlapFraction: " << m.GetMinimumOverlapFraction() << std::endl;
  os << indent << "FitBoneInterfaceValue: " << m.GetFitBoneInterfaceValue() << std::endl;
  os << indent << "NoOverlapValue: " << m.GetNoOverlapValue() << std::endl;
  os << indent << "FiniteDifferenceStep: " << m.GetFiniteDifferenceStep() << std::endl;
  os << indent << "NumberOfEvaluations: " << m.GetNumberOfEvaluations() << std::endl;
}

/** Central differences of a metric, in ITK v4's sign convention (the
 * derivative points downhill): derivative[i] = -(f(p0 + h_i e_i) - f(p0 -
 * h_i e_i)) / (2 h_i); the parameters are p0 again afterwards.
 * \param set sets the metric's parameters
 * \param value evaluates the metric
 * \param step h_i of parameter i */
template <typename TParameters, typename TDerivative, typename TSet, typename TValue, typename TStep>
void
CentralDifferenceDerivative(const TParameters & p0, TSet set, TValue value, TStep step, TDerivative & derivative)
{
  const auto np = p0.GetSize();
  derivative.SetSize(np);
  TParameters p = p0;
  for (decltype(p0.GetSize()) i = 0; i < np; ++i)
  {
    const double h = step(i);
    p[i] = p0[i] + h;
    set(p);
    const double fp = value();
    p[i] = p0[i] - h;
    set(p);
    const double fm = value();
    p[i] = p0[i];
    derivative[i] = -(fp - fm) / (2.0 * h);
  }
  set(p0);
}
} // namespace spinereg
} // namespace itk

#endif
