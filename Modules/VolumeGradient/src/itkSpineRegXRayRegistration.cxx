/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegXRayRegistration.h"
#include "itkBestNeighborOptimizerv4.h"
#include "itkCMAEvolutionStrategyOptimizerv4.h"
#include "itkCommand.h"
#include "itkGradientVolumeFilter.h"
#include "itkMultiThreaderBase.h"
#include "itkPowellOptimizerv4.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegMPIContext.h"
#include "itkSpineRegRigidPose.h"
#include "itkVolumeGradientImageToImageMetric.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <ctime>
#include <cmath>
#include <exception>
#include <limits>
#include <mutex>

namespace itk
{
namespace spinereg
{
namespace
{
VolumeGradientImageToImageMetric::ModeEnum
ToMode(XRayRegistrationMethodEnum m)
{
  switch (m)
  {
    case XRayRegistrationMethodEnum::VRT:
      return VolumeGradientImageToImageMetric::ModeEnum::VRT;
    case XRayRegistrationMethodEnum::VGR:
      return VolumeGradientImageToImageMetric::ModeEnum::VGR;
    case XRayRegistrationMethodEnum::VGC:
      return VolumeGradientImageToImageMetric::ModeEnum::VGC;
    case XRayRegistrationMethodEnum::NormalizedVGC:
      return VolumeGradientImageToImageMetric::ModeEnum::NormalizedVGC;
  }
  return VolumeGradientImageToImageMetric::ModeEnum::VGC;
}
} // namespace

namespace
{
/** Evaluates members of 7 entries (6 pose parameters + the stage index) on
 * the stage's metric, member k on work unit k mod N, each with one internal
 * work unit; a batch smaller than N (a best-neighbour pattern move, one
 * member) gives each member N / size internal work units instead, so no
 * thread idles. The metric's values do not depend on its work units (the
 * renderers' rows are independent, VGC sums fixed chunks in order), so the
 * values do not depend on N (nor on the ranks an MPIPopulationEvaluator
 * spreads the members over). */
class XRayStageEvaluator : public PopulationEvaluator
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(XRayStageEvaluator);
  using Self = XRayStageEvaluator;
  using Superclass = PopulationEvaluator;
  using Pointer = SmartPointer<Self>;
  itkNewMacro(Self);
  itkTypeMacro(XRayStageEvaluator, PopulationEvaluator);

  std::vector<VolumeGradientImageToImageMetric::Pointer> Metrics;
  unsigned int                                           Threads{ 1 };

  void
  Evaluate(const PopulationType & population, ValuesType & values) override
  {
    this->CheckPopulation(population);
    values.assign(population.size(), 0.0);
    std::mutex         lock;
    std::exception_ptr error;
    std::string        which;
    // A one-member batch (a pattern move) spreads its evaluation over every
    // thread; a larger batch runs its members in parallel, each on one thread.
    // Never both: an inner parallel loop started from inside the outer one's
    // work units waits on the same pool and can deadlock when the batch is
    // larger than the pool.
    const unsigned inner = population.size() == 1 ? Threads : 1u;
    auto           one = [&](SizeValueType k) {
      try
      {
        const auto & m = population[k];
        const long   stage = std::lround(m[m.GetSize() - 1]);
        if (stage < 0 || stage >= static_cast<long>(Metrics.size()))
        {
          itkGenericExceptionMacro(<< "stage " << stage << " does not exist");
        }
        ParametersType p(m.GetSize() - 1);
        for (unsigned i = 0; i + 1 < m.GetSize(); ++i)
        {
          p[i] = m[i];
        }
        values[k] = Metrics[stage]->EvaluateAt(p, inner);
      }
      catch (const std::exception & e)
      {
        std::lock_guard<std::mutex> g(lock);
        if (!error)
        {
          error = std::current_exception();
          which = "member " + std::to_string(k) + ": " + e.what();
        }
      }
    };
    const unsigned n = std::max(1u, std::min<unsigned>(Threads, static_cast<unsigned>(population.size())));
    if (n <= 1)
    {
      for (SizeValueType k = 0; k < population.size(); ++k)
      {
        one(k);
      }
    }
    else
    {
      auto mt = MultiThreaderBase::New();
      mt->SetNumberOfWorkUnits(n);
      mt->ParallelizeArray(0, population.size(), one, nullptr);
    }
    if (error)
    {
      itkExceptionMacro(<< "X-ray metric evaluation failed (" << which << ")");
    }
    this->AddEvaluations(population.size());
  }
  unsigned int
  GetNumberOfParameters() const override
  {
    return 7;
  }
  unsigned int
  GetNumberOfWorkers() const override
  {
    return Threads;
  }

protected:
  XRayStageEvaluator() = default;
  ~XRayStageEvaluator() override = default;
};

/** What an optimiser of stage s sees: 6-parameter members, sent on with the
 * stage index appended to the inner (local or MPI) evaluator. */
class XRayStageSelector : public PopulationEvaluator
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(XRayStageSelector);
  using Self = XRayStageSelector;
  using Superclass = PopulationEvaluator;
  using Pointer = SmartPointer<Self>;
  itkNewMacro(Self);
  itkTypeMacro(XRayStageSelector, PopulationEvaluator);

  PopulationEvaluator::Pointer Inner;
  unsigned int                 Stage{ 0 };

  void
  Evaluate(const PopulationType & population, ValuesType & values) override
  {
    this->CheckPopulation(population);
    PopulationType staged(population.size());
    for (size_t k = 0; k < population.size(); ++k)
    {
      staged[k].SetSize(population[k].GetSize() + 1);
      for (unsigned i = 0; i < population[k].GetSize(); ++i)
      {
        staged[k][i] = population[k][i];
      }
      staged[k][population[k].GetSize()] = Stage;
    }
    Inner->Evaluate(staged, values);
    this->AddEvaluations(population.size());
  }
  unsigned int
  GetNumberOfParameters() const override
  {
    return 6;
  }
  unsigned int
  GetNumberOfWorkers() const override
  {
    return Inner->GetNumberOfWorkers();
  }

protected:
  XRayStageSelector() = default;
  ~XRayStageSelector() override = default;
};

void
CheckRegistrationInputs(const PreparedXRayCT &                                 prepared,
                        const std::vector<ProjectionImageType::ConstPointer> & xrays,
                        const std::vector<XRayViewGeometry> &                  views,
                        XRayRegistrationMethodEnum                             method,
                        const XRayRegistrationOptions &                        options)
{
  if (!prepared.Volume)
  {
    itkGenericExceptionMacro(<< "RegisterXRay: the prepared CT has no gradient volume (call PrepareXRayCT)");
  }
  if (method == XRayRegistrationMethodEnum::VRT && !prepared.Volume->AttenuationImage)
  {
    itkGenericExceptionMacro(<< "RegisterXRay: VRT needs a CT prepared with keepAttenuation = true");
  }
  if (method == XRayRegistrationMethodEnum::VGR && !prepared.Volume->Octree.HasBricks())
  {
    itkGenericExceptionMacro(<< "RegisterXRay: VGR needs a CT prepared with buildBricks = true");
  }
  if (xrays.empty() || xrays.size() != views.size())
  {
    itkGenericExceptionMacro(<< "RegisterXRay needs one view per X-ray (got " << xrays.size() << " X-rays and "
                             << views.size() << " views)");
  }
}

RigidTransformType::Pointer
InitialPose(const PreparedXRayCT & prepared, const RigidTransformType * init)
{
  if (init)
  {
    auto inv = InvertRigid(init);
    return ToRigidTransform(init, inv->TransformPoint(prepared.CentroidCT));
  }
  return MakeRigidTransform(prepared.CentroidCT, 0, 0, 0, 0, 0, 0);
}

/** Whether VGR also runs VGC's coarse stages from the start (VGRCaptureWithVGC:
 * two or more views, two or more stages). */
bool
UsesVGCCapture(XRayRegistrationMethodEnum method, const XRayRegistrationOptions & options, size_t views)
{
  return method == XRayRegistrationMethodEnum::VGR && options.VGRCaptureWithVGC && views >= 2 &&
         options.SmoothingSigmaMM.size() >= 2;
}

/** The metric of every coarse-to-fine stage, initialised, on the transform T
 * (for VGR's capture by VGC, VGC's coarse stages after them). */
std::vector<VolumeGradientImageToImageMetric::Pointer>
MakeStageMetrics(const PreparedXRayCT &                                 prepared,
                 const std::vector<ProjectionImageType::ConstPointer> & xrays,
                 const std::vector<XRayViewGeometry> &                  views,
                 XRayRegistrationMethodEnum                             method,
                 const XRayRegistrationOptions &                        options,
                 RigidTransformType *                                   T,
                 unsigned int                                           workUnits)
{
  std::vector<VolumeGradientImageToImageMetric::Pointer> metrics;
  // VGR's capture by VGC (VGRCaptureWithVGC): VGC's coarse stages follow
  // VGR's stages in the list (indices stages .. 2 stages - 2).
  const size_t stages = options.SmoothingSigmaMM.size();
  const bool   capture = UsesVGCCapture(method, options, views.size());
  for (size_t k = 0; k < (capture ? 2 * stages - 1 : stages); ++k)
  {
    const size_t s = k < stages ? k : k - stages;
    if (k >= stages)
    {
      method = XRayRegistrationMethodEnum::VGC;
    }
    auto       metric = VolumeGradientImageToImageMetric::New();
    const bool splat = method == XRayRegistrationMethodEnum::VGC || method == XRayRegistrationMethodEnum::NormalizedVGC;
    const bool coarse = s + 1 < options.SmoothingSigmaMM.size() && prepared.CoarseVolume;
    metric->SetGradientVolume(splat && coarse ? prepared.CoarseVolume : prepared.Volume);
    metric->SetTransform(T);
    metric->SetMode(ToMode(method));
    metric->SetSimilarity(options.Similarity);
    {
      // Rendered modes: the coarse stages sample the rays RenderStepFactor times more sparsely.
      double               step = options.StepLengthMM;
      const ImageBase<3> * img = prepared.Volume->GradientImage
                                   ? static_cast<const ImageBase<3> *>(prepared.Volume->GradientImage.GetPointer())
                                   : static_cast<const ImageBase<3> *>(prepared.Volume->AttenuationImage.GetPointer());
      if (!(step > 0.0) && img)
      {
        const auto & sp = img->GetSpacing();
        step = std::min(sp[0], std::min(sp[1], sp[2]));
      }
      if (s + 1 < options.SmoothingSigmaMM.size() && step > 0.0)
      {
        step *= std::max(1.0, options.CoarseRenderStepFactor);
      }
      else if (method == XRayRegistrationMethodEnum::VGR && step > 0.0)
      {
        step *= std::max(1.0, options.VGRFineStepFactor);
      }
      metric->SetStepLength(step);
    }
    const bool   rendered = method != XRayRegistrationMethodEnum::VGC;
    const double targetPixel = s + 1 < options.SmoothingSigmaMM.size()     ? options.CoarsePixelMM
                               : method == XRayRegistrationMethodEnum::VGR ? options.VGRFinePixelMM
                                                                           : options.FinePixelMM;
    const double pixel = std::min(views[0].GetSpacing()[0], views[0].GetSpacing()[1]);
    unsigned     shrink = rendered ? std::max(1u, static_cast<unsigned>(std::floor(targetPixel / pixel + 1e-9))) : 1u;
    metric->SetDetectorShrinkFactor(shrink);
    metric->SetXRaySmoothingSigma(options.SmoothingSigmaMM[s] / (pixel * shrink));
    metric->SetNumberOfWorkUnits(workUnits);
    for (size_t v = 0; v < views.size(); ++v)
    {
      metric->AddView(views[v], xrays[v]);
    }
    metric->Initialize();
    metrics.push_back(metric);
  }
  return metrics;
}

// Two orthonormal translation-parameter directions that keep the depth of the
// anatomy at the pose's centre c as it is at the start pose T0 (world to CT,
// p_ct = R (p - c) + c + t): the CT point at world c, c + t, lay at the world
// point c + R0^-1 (t - t0) at the start, so the anatomy there has moved by
// -R0^-1 (t - t0), across the world direction `depth` (unit) exactly when t -
// t0 is orthogonal to R0 depth, whatever the rotation since.
std::array<Vector<double, 3>, 2>
TranslationsAcross(const RigidTransformType::MatrixType & R0, const Vector<double, 3> & depth)
{
  Vector<double, 3> a = R0 * depth;
  a.Normalize();
  unsigned least = 0;
  for (unsigned d = 1; d < 3; ++d)
  {
    least = std::abs(a[d]) < std::abs(a[least]) ? d : least;
  }
  Vector<double, 3> u(0.0);
  u[least] = 1.0;
  u -= a * (u * a);
  u.Normalize();
  return { u, CrossProduct(a, u) };
}

bool
UsesMPI(const XRayRegistrationOptions & options)
{
  return options.MPI && options.MPI->IsInitialized() && options.MPI->GetSize() > 1;
}
} // namespace

XRayRegistrationResult
RegisterXRay(const CTImageType *                                    ct,
             const LabelImageType *                                 labels,
             int                                                    level,
             const std::vector<ProjectionImageType::ConstPointer> & xrays,
             const std::vector<XRayViewGeometry> &                  views,
             XRayRegistrationMethodEnum                             method,
             XRayOptimizerEnum                                      optimizer,
             const RigidTransformType *                             init,
             const XRayRegistrationOptions &                        options)
{
  if (xrays.empty() || xrays.size() != views.size())
  {
    itkGenericExceptionMacro(<< "RegisterXRay needs one view per X-ray (got " << xrays.size() << " X-rays and "
                             << views.size() << " views)");
  }
  const auto prepared = PrepareXRayCT(
    ct, labels, level, options, method == XRayRegistrationMethodEnum::VRT, method == XRayRegistrationMethodEnum::VGR);
  auto result = RegisterXRay(prepared, xrays, views, method, optimizer, init, options);
  result.PreprocessingSeconds = prepared.Seconds;
  result.Seconds += prepared.Seconds;
  return result;
}

XRayRegistrationResult
RegisterXRay(const PreparedXRayCT &                                 prepared,
             const std::vector<ProjectionImageType::ConstPointer> & xrays,
             const std::vector<XRayViewGeometry> &                  views,
             XRayRegistrationMethodEnum                             method,
             XRayOptimizerEnum                                      optimizer,
             const RigidTransformType *                             init,
             const XRayRegistrationOptions &                        requested)
{
  const auto         t0 = std::chrono::steady_clock::now();
  const std::clock_t c0 = std::clock();
  CheckRegistrationInputs(prepared, xrays, views, method, requested);
  const XRayRegistrationOptions options = ResolveXRayStageSchedule(prepared, requested);
  if (options.MPI && options.MPI->GetRank() != 0)
  {
    itkGenericExceptionMacro(<< "RegisterXRay runs on MPI rank 0; the other ranks call ServeXRayRegistration");
  }
  const unsigned threads =
    options.NumberOfThreads ? options.NumberOfThreads : MultiThreaderBase::GetGlobalDefaultNumberOfThreads();

  // Pose with its centre at the registered region's centroid (in world space).
  RigidTransformType::Pointer              T = InitialPose(prepared, init);
  const RigidTransformType::ParametersType initialParameters = T->GetParameters();
  const RigidTransformType::MatrixType     startRotation = T->GetMatrix();

  XRayRegistrationResult result;
  result.NumberOfSignificantVoxels = prepared.Volume->Voxels.size();
  result.PreprocessingSeconds = 0.0;
  result.StageSmoothingSigmaMM = options.SmoothingSigmaMM;
  result.StageInitialStep = options.InitialStep;
  result.RegionExtentMM = prepared.RegionExtentMM;

  // Powell evaluates one pose at a time: its metric uses the threads inside
  // each evaluation; the population optimisers spread their members instead.
  const auto metrics =
    MakeStageMetrics(prepared, xrays, views, method, options, T, optimizer == XRayOptimizerEnum::Powell ? threads : 1);
  auto local = XRayStageEvaluator::New();
  local->Metrics = metrics;
  local->Threads = threads;
  PopulationEvaluator::Pointer shared = local.GetPointer();
  if (UsesMPI(options))
  {
    shared = MakePopulationEvaluator(*options.MPI, local);
  }

  OptimizerParameters<double> scales(6);
  for (unsigned k = 0; k < 3; ++k)
  {
    scales[k] = 180.0 / itk::Math::pi; // step 1 = one degree
    scales[k + 3] = 1.0;               // step 1 = one mm
  }
  const unsigned stages = static_cast<unsigned>(options.SmoothingSigmaMM.size());
  SizeValueType  evaluations = 0;
  // History: one entry per iteration / generation, the first of each stage marked.
  bool     stageStarted = false;
  unsigned currentStage = 0;
  auto     record = [&](SizeValueType runEvaluations, double value) {
    const SizeValueType n = evaluations + runEvaluations;
    if (!stageStarted)
    {
      result.HistoryStageStarts.push_back(result.History.size());
      result.History.emplace_back(n, value);
      stageStarted = true;
    }
    else
    {
      result.History.emplace_back(n, std::min(value, result.History.back().second));
    }
    ReportProgress(options.Progress,
                   t0,
                   "stage " + std::to_string(currentStage + 1) + "/" + std::to_string(stages),
                   n,
                   result.History.back().second,
                   static_cast<double>(n) / std::max(1u, options.MaximumEvaluations));
  };
  // One optimiser run of stage s from T's parameters; leaves T at its result,
  // adds its evaluations and returns its final value.
  result.StageEvaluations.assign(stages, 0);
  result.StageSeconds.assign(stages, 0.0);
  result.StageCPUSeconds.assign(stages, 0.0);
  // With one view (DepthWeaklyDetermined, set below) and HoldDepthWithOneView:
  // the two translations across the view's ray (TranslationsAcross), and the
  // best-neighbour search's directions, the three rotations and those two;
  // both empty when the depth is free.
  std::vector<Vector<double, 3>>           across;
  std::vector<OptimizerParameters<double>> heldDepthDirections;
  // metricIndex: the stage's metric (VGC's coarse stages for VGR's capture lie after VGR's).
  auto runStage = [&](unsigned s, XRayOptimizerEnum which, unsigned metricIndex) -> double {
    const auto          stageWall0 = std::chrono::steady_clock::now();
    const std::clock_t  stageCPU0 = std::clock();
    const SizeValueType stageEvaluations0 = evaluations;
    currentStage = s;
    const auto & metric = metrics[metricIndex];
    metric->ResetNumberOfEvaluations();
    auto selector = XRayStageSelector::New();
    selector->Inner = shared;
    selector->Stage = metricIndex;
    const SizeValueType budgetLeft =
      options.MaximumEvaluations > evaluations ? options.MaximumEvaluations - evaluations : 0;
    const double minStep = s + 1 < stages                              ? 0.5 * options.InitialStep[s + 1]
                           : method == XRayRegistrationMethodEnum::VGR ? options.VGRMinimumStep
                                                                       : options.MinimumStep;
    double       value = 0.0;
    if (which == XRayOptimizerEnum::BestNeighbor)
    {
      auto opt = BestNeighborOptimizerv4::New();
      opt->SetMetric(metric);
      opt->SetScales(scales);
      opt->SetPopulationEvaluator(selector);
      opt->SetInitialStepLength(options.InitialStep[s]);
      opt->SetMinimumStepLength(minStep);
      opt->SetMaximumNumberOfEvaluations(budgetLeft);
      opt->SetPatternMoves(options.PatternMoves);
      opt->SetSearchDirections(heldDepthDirections);
      const BestNeighborOptimizerv4 * o = opt;
      auto                            onEvent = [&record, o](const EventObject &) {
        record(o->GetNumberOfEvaluations(), o->GetCurrentMetricValue());
      };
      opt->AddObserver(StartEvent(), onEvent);
      opt->AddObserver(IterationEvent(), onEvent);
      opt->StartOptimization();
      result.StopReason = opt->GetStopConditionDescription();
      result.Converged = opt->GetStopCondition() == BestNeighborOptimizerv4::StopConditionEnum::MinimumStepReached;
      evaluations += opt->GetNumberOfEvaluations();
      value = opt->GetCurrentMetricValue();
    }
    else if (which == XRayOptimizerEnum::CMAES)
    {
      auto opt = CMAEvolutionStrategyOptimizerv4::New();
      opt->SetMetric(metric);
      opt->SetScales(scales);
      opt->SetPopulationEvaluator(selector);
      opt->SetPopulationSize(options.CMAESPopulationSize ? options.CMAESPopulationSize : 12u);
      opt->SetInitialSigma(0.5 * options.InitialStep[s]);
      opt->SetParametersTolerance(0.5 * minStep);
      opt->SetFunctionTolerance(1e-7);
      opt->SetSeed(static_cast<uint64_t>(options.Seed) * 1000003ull + s);
      opt->SetMaximumNumberOfEvaluations(std::max<SizeValueType>(budgetLeft, 1));
      opt->SetNumberOfIterations(0);
      const CMAEvolutionStrategyOptimizerv4 * o = opt;
      opt->AddObserver(IterationEvent(),
                       [&record, o](const EventObject &) { record(o->GetNumberOfEvaluations(), o->GetBestValue()); });
      opt->StartOptimization();
      result.StopReason = opt->GetStopConditionDescription();
      result.Converged = opt->GetNumberOfEvaluations() < budgetLeft;
      T->SetParameters(opt->GetBestPosition());
      evaluations += opt->GetNumberOfEvaluations();
      value = opt->GetBestValue();
    }
    else
    {
      auto opt = PowellOptimizerv4<double>::New();
      opt->SetMetric(metric);
      opt->SetScales(scales);
      opt->SetStepLength(options.InitialStep[s]);
      opt->SetStepTolerance(minStep);
      opt->SetValueTolerance(1e-6);
      opt->SetMaximumIteration(50);
      opt->SetMaximumLineIteration(12);
      const PowellOptimizerv4<double> *        o = opt;
      const VolumeGradientImageToImageMetric * m = metric;
      record(0, metric->EvaluateAt(T->GetParameters(), threads));
      opt->AddObserver(IterationEvent(), [&record, o, m](const EventObject &) {
        record(m->GetNumberOfEvaluations(), o->GetCurrentCost());
      });
      opt->StartOptimization();
      result.StopReason = opt->GetStopConditionDescription();
      result.Converged = opt->GetCurrentIteration() < 50;
      T->SetParameters(opt->GetCurrentPosition());
      evaluations += metric->GetNumberOfEvaluations();
      value = opt->GetCurrentCost();
    }
    result.StageEvaluations[s] += evaluations - stageEvaluations0;
    result.StageSeconds[s] += std::chrono::duration<double>(std::chrono::steady_clock::now() - stageWall0).count();
    result.StageCPUSeconds[s] += static_cast<double>(std::clock() - stageCPU0) / CLOCKS_PER_SEC;
    return value;
  };
  // Every stage, coarse to fine, from T; returns the last stage's final value.
  // viaVGC: VGC's coarse stages, then VGR's last (VGRCaptureWithVGC).
  // upTo: the stages run (the coarse ones only: stages - 1).
  auto runAllStages = [&](bool withExtraStarts, bool viaVGC, unsigned upTo) {
    double lastValue = std::numeric_limits<double>::infinity();
    // Stage s's metric: with viaVGC, VGC's coarse stages (after VGR's own).
    auto stageMetric = [&](unsigned s) { return viaVGC && s + 1 < stages ? stages + s : s; };
    // The stages after the first, from T: the value of the last one run.
    auto runLater = [&](unsigned upToStage) {
      double v = std::numeric_limits<double>::infinity();
      for (unsigned s = 1; s < upToStage; ++s)
      {
        stageStarted = false;
        v = runStage(s, optimizer, stageMetric(s));
      }
      return v;
    };
    for (unsigned s = 0; s < upTo; ++s)
    {
      stageStarted = false;
      const bool     first = s == 0 && stages > 1;
      const unsigned metricIndex = stageMetric(s);
      const auto     which = first && options.CMAESFirstStage ? XRayOptimizerEnum::CMAES : optimizer;
      // Every mode but VRT (whose full DRR per evaluation makes 13 first stages dear).
      const bool     multiStart = method != XRayRegistrationMethodEnum::VRT;
      const unsigned extraStarts =
        views.size() < 2 ? options.SingleViewFirstStageExtraStarts : options.FirstStageExtraStarts;
      if (!first || !multiStart || extraStarts == 0 || !withExtraStarts)
      {
        const double v = runStage(s, which, metricIndex);
        if (s + 1 == stages)
        {
          lastValue = v;
        }
        continue;
      }
      // The first stage from the start and from the start moved by
      // +-FirstStageStartOffset along each translation, then each rotation
      // parameter: the best FirstStageCandidates first-stage results that
      // lie apart go on to the next stages, the lowest last value decides.
      const RigidTransformType::ParametersType                           from = T->GetParameters();
      std::vector<std::pair<double, RigidTransformType::ParametersType>> results;
      const unsigned                                                     extra = std::min(12u, extraStarts);
      // The offsets' axes: tx, ty, tz, rx, ry, rz (a parameter, moved by
      // the offset over its scale); with the depth held, the two
      // translations across the ray (parameter directions) instead of the
      // three.
      std::vector<std::pair<int, Vector<double, 3>>> axes;
      for (const auto & d : across)
      {
        axes.emplace_back(-1, d);
      }
      for (unsigned j = across.empty() ? 0 : 3; j < 6; ++j)
      {
        axes.emplace_back(j < 3 ? j + 3 : j - 3, Vector<double, 3>(0.0)); // Euler3D: angles 0..2, translation 3..5
      }
      for (unsigned k = 0; k <= std::min<unsigned>(extra, 2 * static_cast<unsigned>(axes.size())); ++k)
      {
        RigidTransformType::ParametersType p = from;
        if (k > 0)
        {
          const double sign = (k - 1) % 2 == 0 ? 1.0 : -1.0;
          const auto & axis = axes[(k - 1) / 2];
          if (axis.first >= 0)
          {
            p[axis.first] += sign * options.FirstStageStartOffset / scales[axis.first];
          }
          for (unsigned q = 0; axis.first < 0 && q < 3; ++q)
          {
            p[3 + q] += sign * options.FirstStageStartOffset * axis.second[q];
          }
        }
        T->SetParameters(p);
        const double v = runStage(s, which, metricIndex);
        results.emplace_back(v, T->GetParameters());
      }
      // The best results, in order, each apart from those chosen before it
      // (stable: equal values keep the order of the starts).
      std::stable_sort(
        results.begin(), results.end(), [](const auto & a, const auto & b) { return a.first < b.first; });
      std::vector<RigidTransformType::ParametersType> candidates;
      for (const auto & r : results)
      {
        const bool apart = std::all_of(candidates.begin(), candidates.end(), [&](const auto & c) {
          double d = 0.0;
          for (unsigned q = 0; q < 6; ++q)
          {
            d = std::max(d, std::abs(r.second[q] - c[q]) * scales[q]);
          }
          return d > options.InitialStep[s];
        });
        if (candidates.size() < std::max(1u, options.FirstStageCandidates) && apart)
        {
          candidates.push_back(r.second);
        }
      }
      if (candidates.size() == 1 || upTo < 2)
      {
        T->SetParameters(candidates.front());
        continue;
      }
      // Each candidate through the later stages; the lowest value of the
      // last stage run decides (a first one on ties).
      RigidTransformType::ParametersType best = candidates.front();
      double                             bestValue = std::numeric_limits<double>::infinity();
      for (const auto & c : candidates)
      {
        T->SetParameters(c);
        const double v = runLater(upTo);
        if (v < bestValue)
        {
          bestValue = v;
          best = T->GetParameters();
        }
      }
      T->SetParameters(best);
      if (upTo == stages)
      {
        lastValue = bestValue;
      }
      break;
    }
    return lastValue;
  };
  // Round 1 from the start; each further round (Rounds) runs every stage again
  // from the result, its first stage with its extra starts about it, and is
  // kept only with a lower final value (the same finest-stage measure).
  // Depth: along the first view's ray through the region's centroid (world;
  // the pose's centre, fixed during the search).
  {
    const auto                  centroid = T->GetCenter();
    XRayViewGeometry::PointType c;
    for (int d = 0; d < 3; ++d)
    {
      c[d] = centroid[d];
    }
    auto ray = c - views[0].GetSource();
    ray.Normalize();
    result.DepthDirection = ray;
    result.DepthWeaklyDetermined = true;
    for (size_t v = 1; v < views.size(); ++v)
    {
      auto other = c - views[v].GetSource();
      other.Normalize();
      if (CrossProduct(ray, other).GetNorm() >= 0.5) // sin 30 deg
      {
        result.DepthWeaklyDetermined = false;
      }
    }
  }
  // The further rounds and the wrong-level check need views that fix the
  // depth: with one view they took another level's look-alike more often
  // than they repaired a start (NVGC AP only, synthetic spine: in-plane
  // success 18 -> 6 of 20).
  const bool checks = !result.DepthWeaklyDetermined;
  if (result.DepthWeaklyDetermined && options.HoldDepthWithOneView)
  {
    const auto a = TranslationsAcross(startRotation, result.DepthDirection);
    across.assign(a.begin(), a.end());
    heldDepthDirections.assign(5, OptimizerParameters<double>(6, 0.0));
    for (unsigned k = 0; k < 3; ++k)
    {
      heldDepthDirections[k][k] = 1.0;
      heldDepthDirections[3][3 + k] = across[0][k];
      heldDepthDirections[4][3 + k] = across[1][k];
    }
  }
  double finalValue = runAllStages(true, false, stages);
  // A further run starts only with the evaluations of a whole first round
  // left (a run cut short by the budget would compare a coarse stage's value);
  // a rejected run leaves the kept run's stop reason.
  const SizeValueType firstRound = evaluations;
  auto                budgetAllows = [&]() { return evaluations + firstRound <= options.MaximumEvaluations; };
  std::string         keptStopReason = result.StopReason;
  bool                keptConverged = result.Converged;
  auto                keep = [&](bool accepted) {
    if (accepted)
    {
      keptStopReason = result.StopReason;
      keptConverged = result.Converged;
    }
    result.StopReason = keptStopReason;
    result.Converged = keptConverged;
  };
  for (unsigned round = 1; checks && round < options.Rounds && budgetAllows(); ++round)
  {
    const RigidTransformType::ParametersType kept = T->GetParameters();
    const double                             v = runAllStages(true, false, stages);
    keep(v < finalValue);
    if (v < finalValue)
    {
      finalValue = v;
    }
    else
    {
      T->SetParameters(kept);
    }
  }
  // VGR's capture by VGC, after the rounds: from the start, VGC's coarse
  // stages (the splatting is cheap, and VGR's first-stage failures are
  // rotation optima VGC's coarse stages do not have), then VGR's last stage;
  // the lower final VGR value is kept. It takes what the budget has left.
  if (checks && UsesVGCCapture(method, options, views.size()) && evaluations < options.MaximumEvaluations)
  {
    const RigidTransformType::ParametersType kept = T->GetParameters();
    T->SetParameters(initialParameters);
    runAllStages(true, true, stages - 1);
    // VGR's last stage again only from a pose away from the result so far:
    // within its initial step (scaled) it would end there too.
    double away = 0.0;
    for (unsigned k = 0; k < 6; ++k)
    {
      away = std::max(away, std::abs(T->GetParameters()[k] - kept[k]) * scales[k]);
    }
    const double v = away > options.InitialStep[stages - 1] ? runStage(stages - 1, optimizer, stages - 1)
                                                            : std::numeric_limits<double>::infinity();
    keep(v < finalValue);
    if (v < finalValue)
    {
      finalValue = v;
    }
    else
    {
      T->SetParameters(kept);
    }
  }
  // The wrong-level check: a vertebra's measure can settle on a neighbouring
  // vertebra, which looks alike. From the result moved in CT space by the
  // offset to each labelled neighbour (and, for an end vertebra, the opposite
  // one too), every stage again; a move is taken only with a lower value.
  if (checks && options.CheckNeighbouringLevels && !prepared.NeighbourOffsetsCT.empty())
  {
    // (CT-space move, level step): +1 towards the next label, -1 the previous.
    std::vector<std::pair<Vector<double, 3>, int>> moves;
    for (size_t k = 0; k < prepared.NeighbourOffsetsCT.size(); ++k)
    {
      moves.emplace_back(prepared.NeighbourOffsetsCT[k], prepared.NeighbourLevelSteps[k]);
    }
    if (moves.size() == 1)
    {
      moves.emplace_back(-moves.front().first, -moves.front().second);
    }
    const RigidTransformType::ParametersType kept = T->GetParameters();
    RigidTransformType::ParametersType       best = kept;
    for (const auto & move : moves)
    {
      if (!budgetAllows())
      {
        break;
      }
      RigidTransformType::ParametersType p = kept;
      for (unsigned d = 0; d < 3; ++d)
      {
        p[3 + d] += move.first[d];
      }
      T->SetParameters(p);
      const double v = runAllStages(false, false, stages);
      keep(v < finalValue);
      if (v < finalValue)
      {
        finalValue = v;
        best = T->GetParameters();
        result.LevelShift = move.second;
      }
    }
    T->SetParameters(best);
  }
  // Report both values with the finest stage's metric.
  const auto & last = metrics[stages - 1];
  result.MetricFinal = last->EvaluateAt(T->GetParameters(), 1);
  result.MetricInitial = last->EvaluateAt(initialParameters, 1);
  result.Evaluations = evaluations;
  result.Transform = T;
  // The last entry: the final pose's value (the best of the last stage).
  if (result.History.empty() || result.History.back().first != evaluations)
  {
    result.History.emplace_back(evaluations, result.MetricFinal);
  }
  else
  {
    result.History.back().second = result.MetricFinal;
  }
  result.Seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  result.CPUSeconds = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
  return result;
}

int
ServeXRayRegistration(const PreparedXRayCT &                                 prepared,
                      const std::vector<ProjectionImageType::ConstPointer> & xrays,
                      const std::vector<XRayViewGeometry> &                  views,
                      XRayRegistrationMethodEnum                             method,
                      const RigidTransformType *                             init,
                      const XRayRegistrationOptions &                        options)
{
  if (!options.MPI || options.MPI->IsMaster())
  {
    itkGenericExceptionMacro(<< "ServeXRayRegistration runs on MPI worker ranks (rank > 0) only");
  }
  XRayStageEvaluator::Pointer local;
  std::string                 why;
  try
  {
    CheckRegistrationInputs(prepared, xrays, views, method, options);
    const unsigned threads =
      options.NumberOfThreads ? options.NumberOfThreads : MultiThreaderBase::GetGlobalDefaultNumberOfThreads();
    auto T = InitialPose(prepared, init);
    local = XRayStageEvaluator::New();
    local->Metrics =
      MakeStageMetrics(prepared, xrays, views, method, ResolveXRayStageSchedule(prepared, options), T, 1);
    local->Threads = threads;
  }
  catch (const std::exception & e)
  {
    local = nullptr;
    why = std::string("rank ") + std::to_string(options.MPI->GetRank()) + " could not set up: " + e.what();
  }
  return options.MPI->WorkerLoop(local.GetPointer(), why);
}

double
ComputeInPlaneTargetRegistrationError(const RigidTransformType *            estimate,
                                      const RigidTransformType *            truth,
                                      const std::vector<Point<double, 3>> & worldPoints,
                                      const XRayViewGeometry &              view)
{
  if (!estimate || !truth)
  {
    itkGenericExceptionMacro(<< "ComputeInPlaneTargetRegistrationError: null transform");
  }
  if (worldPoints.empty())
  {
    itkGenericExceptionMacro(<< "ComputeInPlaneTargetRegistrationError: no target point");
  }
  auto   inverse = InvertRigid(estimate);
  double sum = 0.0;
  for (const auto & p : worldPoints)
  {
    const auto        q = inverse->TransformPoint(truth->TransformPoint(p));
    Vector<double, 3> e = q - p;
    Vector<double, 3> ray = p - view.GetSource();
    const double      len = ray.GetNorm();
    if (!(len > 0.0))
    {
      itkGenericExceptionMacro(<< "ComputeInPlaneTargetRegistrationError: a target point is at the source");
    }
    ray /= len;
    e -= ray * (e * ray);
    sum += e.GetSquaredNorm();
  }
  return std::sqrt(sum / worldPoints.size());
}

std::string
XRayRegistrationResultToJSON(const XRayRegistrationResult & r, XRayRegistrationMethodEnum method)
{
  nlohmann::json j;
  j["metric_initial"] = r.MetricInitial;
  j["metric_final"] = r.MetricFinal;
  j["evaluations"] = r.Evaluations;
  j["seconds"] = r.Seconds;
  j["converged"] = r.Converged;
  j["stop_reason"] = r.StopReason;
  j["method"] = XRayRegistrationMethodToString(method);
  j["significant_voxels"] = r.NumberOfSignificantVoxels;
  j["preprocessing_seconds"] = r.PreprocessingSeconds;
  j["cpu_seconds"] = r.CPUSeconds;
  j["history"] = nlohmann::json::array();
  for (const auto & h : r.History)
  {
    j["history"].push_back({ h.first, h.second });
  }
  j["history_stage_starts"] = r.HistoryStageStarts;
  j["stage_smoothing_sigma_mm"] = r.StageSmoothingSigmaMM;
  j["stage_initial_step"] = r.StageInitialStep;
  j["region_extent_mm"] = r.RegionExtentMM;
  j["stage_evaluations"] = r.StageEvaluations;
  j["stage_seconds"] = r.StageSeconds;
  j["stage_cpu_seconds"] = r.StageCPUSeconds;
  j["level_shift"] = r.LevelShift;
  j["depth_weakly_determined"] = r.DepthWeaklyDetermined;
  j["depth_direction"] = { r.DepthDirection[0], r.DepthDirection[1], r.DepthDirection[2] };
  if (r.Transform)
  {
    const auto p = r.Transform->GetParameters();
    const auto c = r.Transform->GetCenter();
    j["parameters"] = { p[0], p[1], p[2], p[3], p[4], p[5] };
    j["center"] = { c[0], c[1], c[2] };
  }
  return j.dump(2);
}

} // namespace spinereg
} // namespace itk
