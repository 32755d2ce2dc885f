/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkRadiativeGaussianRegistration.h"
#include "itkRadiativeGaussianSource.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegResampleCT.h"
#include "itkSpineRegRigidPose.h"

#include "itkCorrelationImageToImageMetricv4.h"
#include "itkImageMomentsCalculator.h"
#include "itkImageRegistrationMethodv4.h"
#include "itkLinearInterpolateImageFunction.h"
#include "itkResampleImageFilter.h"
#include "itkMattesMutualInformationImageToImageMetricv4.h"
#include "itkRegistrationParameterScalesFromPhysicalShift.h"
#include "itkRegularStepGradientDescentOptimizerv4.h"

#include <chrono>
#include <ctime>
#include <fstream>
#include <limits>

namespace itk
{
namespace spinereg
{
DensityImageType::Pointer
VoxelizeOnBoundingGrid(const RadiativeGaussianSet & set, double spacing, double k)
{
  if (!(spacing > 0))
  {
    itkGenericExceptionMacro(<< "VoxelizeOnBoundingGrid: the spacing must be positive");
  }
  std::array<double, 3> lo, hi;
  set.ComputeBoundingBox(k, lo, hi);
  auto                                 source = RadiativeGaussianSource::New();
  RadiativeGaussianSource::SizeType    size;
  RadiativeGaussianSource::SpacingType sp;
  RadiativeGaussianSource::PointType   org;
  for (int d = 0; d < 3; ++d)
  {
    sp[d] = spacing;
    size[d] = static_cast<SizeValueType>(std::ceil((hi[d] - lo[d]) / spacing)) + 1;
    org[d] = lo[d];
  }
  source->SetSize(size);
  source->SetSpacing(sp);
  source->SetOrigin(org);
  source->SetGaussians(set);
  source->Update();
  DensityImageType::Pointer out = source->GetOutput();
  out->DisconnectPipeline();
  return out;
}

namespace
{
using OptimizerType = RegularStepGradientDescentOptimizerv4<double>;
using MetricBaseType = ImageToImageMetricv4<DensityImageType, DensityImageType>;

// The v4 metrics split their points into as many work units as the threader
// has threads, and sum the per-unit results: a different thread count
// changes the summation order (and the last bits of every value). These
// subclasses fix the number of work units, so that the result does not depend
// on the number of threads.
constexpr ThreadIdType MetricWorkUnits = 8;

class FixedUnitsCorrelationMetric : public CorrelationImageToImageMetricv4<DensityImageType, DensityImageType>
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(FixedUnitsCorrelationMetric);
  using Self = FixedUnitsCorrelationMetric;
  using Superclass = CorrelationImageToImageMetricv4<DensityImageType, DensityImageType>;
  using Pointer = SmartPointer<Self>;
  itkNewMacro(Self);
  itkTypeMacro(FixedUnitsCorrelationMetric, CorrelationImageToImageMetricv4);

protected:
  FixedUnitsCorrelationMetric()
  {
    this->m_DenseGetValueAndDerivativeThreader->SetNumberOfWorkUnits(MetricWorkUnits);
    this->m_SparseGetValueAndDerivativeThreader->SetNumberOfWorkUnits(MetricWorkUnits);
    this->m_HelperDenseThreader->SetNumberOfWorkUnits(MetricWorkUnits);
    this->m_HelperSparseThreader->SetNumberOfWorkUnits(MetricWorkUnits);
  }
  ~FixedUnitsCorrelationMetric() override = default;
};

class FixedUnitsMattesMetric : public MattesMutualInformationImageToImageMetricv4<DensityImageType, DensityImageType>
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(FixedUnitsMattesMetric);
  using Self = FixedUnitsMattesMetric;
  using Superclass = MattesMutualInformationImageToImageMetricv4<DensityImageType, DensityImageType>;
  using Pointer = SmartPointer<Self>;
  itkNewMacro(Self);
  itkTypeMacro(FixedUnitsMattesMetric, MattesMutualInformationImageToImageMetricv4);

protected:
  FixedUnitsMattesMetric()
  {
    this->m_DenseGetValueAndDerivativeThreader->SetNumberOfWorkUnits(MetricWorkUnits);
    this->m_SparseGetValueAndDerivativeThreader->SetNumberOfWorkUnits(MetricWorkUnits);
  }
  ~FixedUnitsMattesMetric() override = default;
};

MetricBaseType::Pointer
MakeMetric(const std::string & name)
{
  if (name == "correlation")
  {
    return FixedUnitsCorrelationMetric::New().GetPointer();
  }
  if (name == "mattes")
  {
    auto m = FixedUnitsMattesMetric::New();
    m->SetNumberOfHistogramBins(32);
    return m.GetPointer();
  }
  itkGenericExceptionMacro(<< "unknown 3D/3D metric \"" << name << "\" (correlation or mattes)");
}

} // namespace

Rigid3DRegistrationResult
RegisterVolumes3D(const DensityImageType *           fixed,
                  const DensityImageType *           moving,
                  const RigidTransformType *         initial,
                  const Rigid3DRegistrationOptions & options,
                  SizeValueType                      historyEvaluationOffset)
{
  CheckImageIsUsable(fixed, "reconstruction");
  CheckImageIsUsable(moving, "CT vertebra");
  if (options.ShrinkFactors.empty() || options.ShrinkFactors.size() != options.SmoothingSigmasMM.size())
  {
    itkGenericExceptionMacro(
      << "RegisterVolumes3D: shrink factors and smoothing sigmas must be non-empty and of equal length");
  }
  // Centre of rotation: the fixed image's centroid.
  auto moments = ImageMomentsCalculator<DensityImageType>::New();
  moments->SetImage(fixed);
  moments->Compute();
  if (!(moments->GetTotalMass() > 0))
  {
    itkGenericExceptionMacro(<< "RegisterVolumes3D: the reconstruction is empty (zero mass)");
  }
  RigidTransformType::InputPointType centre;
  for (int d = 0; d < 3; ++d)
  {
    centre[d] = moments->GetCenterOfGravity()[d];
  }
  RigidTransformType::Pointer start = initial ? ToRigidTransform(initial, centre) : RigidTransformType::New();
  if (!initial)
  {
    start->SetCenter(centre);
  }
  Rigid3DRegistrationResult result;

  using RegistrationType = ImageRegistrationMethodv4<DensityImageType, DensityImageType, RigidTransformType>;
  auto registration = RegistrationType::New();
  auto metric = MakeMetric(options.Metric);
  // Gradients by central differences at the sample points, not a gradient image of the whole CT crop.
  metric->SetUseFixedImageGradientFilter(false);
  metric->SetUseMovingImageGradientFilter(false);
  auto optimizer = OptimizerType::New();
  auto scales = RegistrationParameterScalesFromPhysicalShift<MetricBaseType>::New();
  scales->SetMetric(metric);
  optimizer->SetScalesEstimator(scales);
  optimizer->SetLearningRate(options.LearningRate);
  optimizer->SetMinimumStepLength(options.MinimumStepLength);
  optimizer->SetRelaxationFactor(0.6);
  optimizer->SetNumberOfIterations(options.Iterations);
  optimizer->SetGradientMagnitudeTolerance(1e-8);
  optimizer->SetDoEstimateLearningRateOnce(false);
  optimizer->SetDoEstimateLearningRateAtEachIteration(false);
  unsigned int iterations = 0;
  bool         haveInitial = false;
  auto         tx = RigidTransformType::New();
  tx->SetFixedParameters(start->GetFixedParameters());
  tx->SetParameters(start->GetParameters());
  // The value an iteration reports was computed at the pose before its step:
  // the pose the previous iteration left (or the level's start).
  RigidTransformType::ParametersType evaluated = tx->GetParameters();
  RigidTransformType::ParametersType best = tx->GetParameters();
  double                             bestValue = std::numeric_limits<double>::infinity();
  SizeValueType                      evaluations = historyEvaluationOffset;
  bool                               levelStart = true;
  const auto                         registrationStart = std::chrono::steady_clock::now();
  registration->AddObserver(MultiResolutionIterationEvent(), [&](const EventObject &) { levelStart = true; });
  optimizer->AddObserver(IterationEvent(), [&](const EventObject &) {
    ++iterations;
    ++evaluations;
    const double value = optimizer->GetValue();
    if (!haveInitial)
    {
      // The value the first iteration computed, at the start pose (before its step).
      result.MetricInitial = value;
      haveInitial = true;
    }
    if (levelStart)
    {
      // A new pyramid level: a new measure, the best value restarts.
      result.HistoryLevelStarts.push_back(result.History.size());
      bestValue = std::numeric_limits<double>::infinity();
      levelStart = false;
    }
    if (value < bestValue)
    {
      bestValue = value;
      best = evaluated;
    }
    result.History.emplace_back(evaluations, bestValue);
    evaluated = tx->GetParameters();
    spinereg::ReportProgress(options.Progress, registrationStart, "3D/3D", evaluations, bestValue, 0.0);
  });
  registration->SetFixedImage(fixed);
  registration->SetMovingImage(moving);
  registration->SetMetric(metric);
  registration->SetOptimizer(optimizer);
  registration->SetInitialTransform(tx);
  registration->InPlaceOn();
  const unsigned                             levels = static_cast<unsigned>(options.ShrinkFactors.size());
  RegistrationType::ShrinkFactorsArrayType   shrink(levels);
  RegistrationType::SmoothingSigmasArrayType sigmas(levels);
  for (unsigned l = 0; l < levels; ++l)
  {
    shrink[l] = options.ShrinkFactors[l];
    sigmas[l] = options.SmoothingSigmasMM[l];
  }
  registration->SetNumberOfLevels(levels);
  registration->SetShrinkFactorsPerLevel(shrink);
  registration->SetSmoothingSigmasPerLevel(sigmas);
  registration->SetSmoothingSigmasAreSpecifiedInPhysicalUnits(true);
  if (options.SamplingPercentage < 1.0)
  {
    registration->SetMetricSamplingStrategy(RegistrationType::MetricSamplingStrategyType::REGULAR);
    registration->SetMetricSamplingPercentage(std::max(0.01, options.SamplingPercentage));
    registration->MetricSamplingReinitializeSeed(20250828);
  }
  registration->Update();
  result.Iterations = iterations;
  result.StopReason = optimizer->GetStopConditionDescription();
  result.Converged = result.StopReason.find("Maximum number of iterations") == std::string::npos;
  // The optimised (sampled) metric at the final pose; the moving transform holds it (in place).
  result.MetricFinal = metric->GetValue();
  ++evaluations;
  if (levelStart)
  {
    // The last level made no iteration (stopped at once): the final pose is its only evaluation.
    result.HistoryLevelStarts.push_back(result.History.size());
    bestValue = std::numeric_limits<double>::infinity();
  }
  if (bestValue < result.MetricFinal)
  {
    // The last step went uphill: return the best pose of the last level.
    tx->SetParameters(best);
    result.MetricFinal = metric->GetValue();
    ++evaluations;
  }
  result.History.emplace_back(evaluations, result.MetricFinal);
  result.Evaluations = static_cast<unsigned int>(evaluations - historyEvaluationOffset);
  result.Transform = RigidTransformType::New();
  result.Transform->SetFixedParameters(tx->GetFixedParameters());
  result.Transform->SetParameters(tx->GetParameters());
  if (!haveInitial)
  {
    result.MetricInitial = result.MetricFinal;
  }
  return result;
}

ReconstructionQuality
ComputeReconstructionQuality(const DensityImageType *   reconstruction,
                             const RigidTransformType * truth,
                             const DensityImageType *   truthVertebra)
{
  CheckImageIsUsable(reconstruction, "reconstruction");
  CheckImageIsUsable(truthVertebra, "truth vertebra");
  if (!truth)
  {
    itkGenericExceptionMacro(<< "ComputeReconstructionQuality: null transform");
  }
  // Output (CT) point x samples the reconstruction at truth^-1(x).
  using ResampleType = ResampleImageFilter<DensityImageType, DensityImageType>;
  auto resample = ResampleType::New();
  resample->SetInput(reconstruction);
  resample->SetReferenceImage(truthVertebra);
  resample->UseReferenceImageOn();
  resample->SetTransform(InvertRigid(truth));
  resample->SetInterpolator(LinearInterpolateImageFunction<DensityImageType, double>::New());
  resample->SetDefaultPixelValue(0.0f);
  resample->Update();
  ReconstructionQuality q;
  q.SSIM = ComputeImageSSIM(resample->GetOutput(), truthVertebra);
  q.PSNR = ComputeImagePSNR(resample->GetOutput(), truthVertebra);
  return q;
}

GaussianVertebraPreparation
PrepareGaussianVertebra(const CTImageType *                 ct,
                        const LabelImageType *              labels,
                        int                                 level,
                        const GaussianRegistrationOptions & options)
{
  const auto                  t0 = std::chrono::steady_clock::now();
  GaussianVertebraPreparation out;
  // A thick-voxel CT: the vertebra and its surroundings (the fit's and the
  // target's margins) on a finer grid.
  CTImageType::Pointer    fineCT;
  LabelImageType::Pointer fineLabels;
  if (ct && labels)
  {
    const auto & sp = ct->GetSpacing();
    const double margin = std::max(options.PriorFit.MarginMM, GaussianRegistrationTargetMarginMM) + 3.0;
    const double smallest = std::min(sp[0], std::min(sp[1], sp[2]));
    if (ResampleCoarseCT(ct,
                         labels,
                         level,
                         options.MaximumCTSpacingMM,
                         static_cast<unsigned>(std::ceil(margin / smallest)),
                         0,
                         fineCT,
                         fineLabels))
    {
      ct = fineCT;
      labels = fineLabels;
    }
  }
  out.Target = ComputeVertebraAttenuation(
    ct, labels, level, options.PriorFit.MuWater, GaussianRegistrationTargetMarginMM, options.PriorFit.BackgroundHU);
  if (options.Prior.Empty())
  {
    auto fit = FitRadiativeGaussianPrior(ct, labels, level, options.PriorFit);
    out.Prior = fit.Gaussians;
    out.PriorPSNR = fit.PSNR;
    out.PriorSSIM = fit.SSIM;
  }
  else
  {
    out.Prior = options.Prior;
  }
  out.Prior.Validate();
  out.Seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

GaussianVertebraPreparation
PrepareGaussianVertebra(const CTImageType *                 ct,
                        const LabelImageType *              labels,
                        int                                 level,
                        const GaussianRegistrationOptions & options,
                        const std::string &                 priorFile)
{
  if (priorFile.empty() || !std::ifstream(priorFile).good())
  {
    auto prep = PrepareGaussianVertebra(ct, labels, level, options);
    if (!priorFile.empty())
    {
      prep.Prior.Write(priorFile);
    }
    return prep;
  }
  const auto                  t0 = std::chrono::steady_clock::now();
  GaussianRegistrationOptions o = options;
  o.Prior = RadiativeGaussianSet::Read(priorFile);
  if (o.Prior.Empty())
  {
    itkGenericExceptionMacro(<< "the prior file \"" << priorFile << "\" holds no Gaussian");
  }
  auto         prep = PrepareGaussianVertebra(ct, labels, level, o);
  const auto   info = GetLabelInfo(labels, level);
  const auto   c = prep.Prior.ComputeCentroid();
  const double d = std::sqrt((c[0] - info.Centroid[0]) * (c[0] - info.Centroid[0]) +
                             (c[1] - info.Centroid[1]) * (c[1] - info.Centroid[1]) +
                             (c[2] - info.Centroid[2]) * (c[2] - info.Centroid[2]));
  if (!(d < 10.0))
  {
    itkGenericExceptionMacro(<< "the prior in \"" << priorFile << "\" does not lie on vertebra " << level
                             << " of this CT (its centroid is " << d << " mm from the label's)");
  }
  prep.PriorFromFile = true;
  prep.Seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return prep;
}

GaussianRegistrationResult
RegisterGaussian(const CTImageType *                                    ct,
                 const LabelImageType *                                 labels,
                 int                                                    level,
                 const std::vector<ProjectionImageType::ConstPointer> & xrays,
                 const std::vector<XRayViewGeometry> &                  views,
                 const RigidTransformType *                             init,
                 const GaussianRegistrationOptions &                    options)
{
  using Clock = std::chrono::steady_clock;
  GaussianRegistrationResult result;
  // The CT side (preoperative): the vertebra's attenuation and its prior, unless given.
  auto                           t0 = Clock::now();
  RadiativeGaussianSet           prior = options.Prior;
  DensityImageType::ConstPointer target = options.Target;
  if (prior.Empty() || !target)
  {
    GaussianRegistrationOptions o = options;
    if (target)
    {
      o.Prior.Clear(); // fit it below
    }
    auto prep = PrepareGaussianVertebra(ct, labels, level, o);
    if (prior.Empty())
    {
      prior = prep.Prior;
      result.PriorPSNR = prep.PriorPSNR;
      result.PriorSSIM = prep.PriorSSIM;
    }
    if (!target)
    {
      target = prep.Target.GetPointer();
    }
  }
  else
  {
    CheckImageIsUsable(target.GetPointer(), "CT vertebra");
  }
  prior.Validate();
  result.NumberOfGaussians = prior.GetNumberOfGaussians();
  result.PriorSeconds = std::chrono::duration<double>(Clock::now() - t0).count();

  // Intraoperative: reconstruction from the X-rays, then 3D/3D.
  auto               t1 = Clock::now();
  const std::clock_t c1 = std::clock();
  auto               predictor = PriorRefinementGaussianPredictor::New();
  predictor->SetPrior(prior);
  predictor->SetInitialTransform(init);
  PriorRefinementOptions reconstruction = options.Reconstruction;
  if (!reconstruction.Progress)
  {
    reconstruction.Progress = options.Progress;
  }
  predictor->SetOptions(reconstruction);
  result.Gaussians = predictor->Predict(xrays, views);
  result.Reconstruction = VoxelizeOnBoundingGrid(result.Gaussians, options.ReconstructionSpacing, 2.5);
  result.PoseLossInitial = predictor->GetInitialLoss();
  result.PoseLossFinal = predictor->GetFinalPoseLoss();
  result.ProjectionSSIM = predictor->GetFinalProjectionSSIM();
  auto               t2 = Clock::now();
  const std::clock_t c2 = std::clock();
  result.ReconstructionSeconds = std::chrono::duration<double>(t2 - t1).count();
  result.ReconstructionCPUSeconds = static_cast<double>(c2 - c1) / CLOCKS_PER_SEC;

  result.ReconstructionTransform = predictor->GetEstimatedTransform();
  RigidTransformType::Pointer start;
  if (options.InitializeFromReconstruction)
  {
    start = predictor->GetEstimatedTransform();
  }
  else
  {
    start = RigidTransformType::New();
    if (init)
    {
      start->SetFixedParameters(init->GetFixedParameters());
      start->SetParameters(init->GetParameters());
    }
  }
  Rigid3DRegistrationOptions registration = options.Registration;
  if (!registration.Progress)
  {
    registration.Progress = options.Progress;
  }
  auto reg = RegisterVolumes3D(result.Reconstruction, target, start, registration, predictor->GetNumberOfEvaluations());
  result.RegistrationSeconds = std::chrono::duration<double>(Clock::now() - t2).count();
  result.RegistrationCPUSeconds = static_cast<double>(std::clock() - c2) / CLOCKS_PER_SEC;
  result.Seconds = result.ReconstructionSeconds + result.RegistrationSeconds;
  result.Transform = reg.Transform;
  result.MetricInitial = reg.MetricInitial;
  result.MetricFinal = reg.MetricFinal;
  result.Evaluations = predictor->GetNumberOfEvaluations() + reg.Evaluations;
  result.History = reg.History;
  result.HistoryLevelStarts = reg.HistoryLevelStarts;
  result.ReconstructionHistory = predictor->GetHistory();
  result.ReconstructionHistoryLevelStarts = predictor->GetHistoryLevelStarts();
  result.Converged = reg.Converged;
  result.StopReason = reg.StopReason;
  return result;
}

} // namespace spinereg
} // namespace itk
