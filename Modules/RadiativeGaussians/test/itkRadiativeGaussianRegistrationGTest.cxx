/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkRadiativeGaussianPredictor.h"
#include "itkRadiativeGaussianPriorFit.h"
#include "itkRadiativeGaussianProjector.h"
#include "itkRadiativeGaussianRegistration.h"
#include "itkRadiativeGaussianSource.h"
#include "itkRadiativeGaussianTestVertebra.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkVersor.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <random>

using namespace itk::spinereg;

namespace
{
RigidTransformType::Pointer
TruePose()
{
  RigidTransformType::InputPointType c;
  c.Fill(0.0);
  return MakeRigidTransform(c, 0.06, -0.04, 0.09, 2.0, -3.0, 100.0);
}

RigidTransformType::Pointer
Perturbed(const RigidTransformType * t, double deg, double mm)
{
  auto         p = t->GetParameters();
  const double r = deg * M_PI / 180.0;
  const double d[6] = { r, -r, 0.8 * r, mm, -0.8 * mm, 0.6 * mm };
  for (int k = 0; k < 6; ++k)
  {
    p[k] += d[k];
  }
  auto out = RigidTransformType::New();
  out->SetFixedParameters(t->GetFixedParameters());
  out->SetParameters(p);
  return out;
}

struct Scene
{
  radgstest::TestCase                            Case;
  std::vector<itk::XRayViewGeometry>             Views;
  std::vector<ProjectionImageType::ConstPointer> XRays;
  RigidTransformType::Pointer                    Truth;
};

const Scene &
GetScene()
{
  static Scene scene = [] {
    Scene s;
    s.Case = radgstest::MakeVertebraCT(1.0);
    s.Truth = TruePose();
    CTImageType::PointType c;
    c[0] = 0;
    c[1] = 0;
    c[2] = 100;
    const auto iso = s.Truth->GetInverseTransform()->TransformPoint(c);
    for (double gantry : { 0.0, 90.0 })
    {
      s.Views.push_back(radgstest::TestView(gantry, iso));
      s.XRays.push_back(radgstest::RayCast(s.Case.CT, s.Views.back(), s.Truth).GetPointer());
    }
    return s;
  }();
  return scene;
}

RadiativeGaussianPriorOptions
FastPrior()
{
  RadiativeGaussianPriorOptions o;
  o.LatticeSpacing = 3.0;
  o.ShrinkFactor = 2;
  o.Iterations = 80;
  return o;
}

// A convergence history: non-empty, evaluations increasing, best value
// non-increasing within each level (levels start at the given indices, the first at 0).
void
CheckHistory(const std::vector<std::pair<itk::SizeValueType, double>> & history,
             const std::vector<size_t> &                                levelStarts,
             const char *                                               what)
{
  ASSERT_FALSE(history.empty()) << what;
  ASSERT_FALSE(levelStarts.empty()) << what;
  EXPECT_EQ(levelStarts[0], 0u) << what;
  for (size_t k = 1; k < history.size(); ++k)
  {
    EXPECT_GT(history[k].first, history[k - 1].first) << what << " entry " << k;
    if (std::find(levelStarts.begin(), levelStarts.end(), k) == levelStarts.end())
    {
      EXPECT_LE(history[k].second, history[k - 1].second) << what << " entry " << k;
    }
  }
}

double
VertebraTRE(const RigidTransformType * estimate, const RigidTransformType * truth, const LabelImageType * labels)
{
  // TRE over the label's bounding-box corners, expressed in the world (truth^-1 of the CT corners).
  const auto    info = GetLabelInfo(labels, 22);
  PointListType world;
  auto          inv = truth->GetInverseTransform();
  for (const auto & p : info.Corners)
  {
    world.push_back(inv->TransformPoint(p));
  }
  return ComputeTargetRegistrationError(estimate, truth, world);
}
} // namespace

TEST(RadiativeGaussianPriorFit, FitsTheCTVertebra)
{
  const auto & s = GetScene();
  const auto   fit = FitRadiativeGaussianPrior(s.Case.CT, s.Case.Labels, 22, FastPrior());
  std::cout << "prior: N = " << fit.Gaussians.GetNumberOfGaussians() << ", PSNR = " << fit.PSNR
            << " dB, SSIM = " << fit.SSIM << ", loss " << fit.InitialLoss << " -> " << fit.FinalLoss << ", "
            << fit.Seconds << " s" << std::endl;
  EXPECT_GT(fit.Gaussians.GetNumberOfGaussians(), 100u);
  EXPECT_LT(fit.FinalLoss, 0.5 * fit.InitialLoss);
  EXPECT_GT(fit.PSNR, 17.0); // on the full-resolution attenuation, sharp cortical shell included
  EXPECT_GT(fit.SSIM, 0.7);
  // The fit lies where the vertebra is: its centroid matches the label's.
  const auto c = fit.Gaussians.ComputeCentroid();
  const auto info = GetLabelInfo(s.Case.Labels, 22);
  for (int d = 0; d < 3; ++d)
  {
    EXPECT_NEAR(c[d], info.Centroid[d], 2.0);
  }
  // An empty label is an error.
  EXPECT_THROW(FitRadiativeGaussianPrior(s.Case.CT, s.Case.Labels, 23, FastPrior()), itk::ExceptionObject);
}

TEST(RadiativeGaussianPredictor, ReconstructionFromOwnProjectionsImprovesSSIM)
{
  // A known set (the truth), its two exact projections, and a wrong start:
  // the truth perturbed per Gaussian and moved rigidly.
  const auto &               s = GetScene();
  const auto                 fit = FitRadiativeGaussianPrior(s.Case.CT, s.Case.Labels, 22, FastPrior());
  const auto                 truthWorld = fit.Gaussians.Transformed(InvertRigid(s.Truth));
  itk::RadiativeGaussianSet  guess = fit.Gaussians;
  std::mt19937               rng(17);
  std::normal_distribution<> n(0, 1);
  for (unsigned i = 0; i < guess.GetNumberOfGaussians(); ++i)
  {
    double * p = guess.GetGaussianParameters(i);
    p[0] *= std::max(0.2, 1 + 0.3 * n(rng));
    for (int d = 1; d < 4; ++d)
    {
      p[d] += 0.8 * n(rng);
    }
    for (int d = 8; d < 11; ++d)
    {
      p[d] += 0.15 * n(rng);
    }
  }
  std::vector<ProjectionImageType::ConstPointer> xrays;
  for (const auto & v : s.Views)
  {
    auto pr = itk::RadiativeGaussianProjector::New();
    pr->SetGaussians(truthWorld);
    pr->SetView(v);
    xrays.push_back(pr->Render().GetPointer());
  }
  auto init = Perturbed(s.Truth, 3.0, 3.0);
  auto predictor = itk::PriorRefinementGaussianPredictor::New();
  predictor->SetPrior(guess);
  predictor->SetInitialTransform(init);
  itk::PriorRefinementOptions o;
  o.RefineIterations = 40;
  o.PriorWeight = 0.0;
  predictor->SetOptions(o);
  const auto result = predictor->Predict(xrays, s.Views);
  // Score on a common world grid around the truth.
  auto truthVol = VoxelizeOnBoundingGrid(truthWorld, 1.5, 3.0);
  auto voxelize = [&](const itk::RadiativeGaussianSet & set) {
    auto src = itk::RadiativeGaussianSource::New();
    src->SetReferenceImage(truthVol);
    src->SetGaussians(set);
    src->Update();
    DensityImageType::Pointer out = src->GetOutput();
    out->DisconnectPipeline();
    return out;
  };
  const double ssimStart = ComputeImageSSIM(voxelize(guess.Transformed(InvertRigid(init))), truthVol);
  const double ssimEnd = ComputeImageSSIM(voxelize(result), truthVol);
  std::cout << "reconstruction SSIM " << ssimStart << " -> " << ssimEnd << ", pose loss " << predictor->GetInitialLoss()
            << " -> " << predictor->GetFinalPoseLoss() << ", projection SSIM " << predictor->GetFinalProjectionSSIM()
            << std::endl;
  EXPECT_GT(ssimEnd, ssimStart + 0.1);
  EXPECT_LT(predictor->GetFinalPoseLoss(), predictor->GetInitialLoss());
  EXPECT_GT(predictor->GetFinalProjectionSSIM(), 0.8);
}

namespace
{
// Stage 1 alone (no refinement) of the prior from `init` with options `o`.
itk::PriorRefinementGaussianPredictor::Pointer
RunStageOne(const itk::RadiativeGaussianSet &                      prior,
            const RigidTransformType *                             init,
            itk::PriorRefinementOptions                            o,
            const std::vector<ProjectionImageType::ConstPointer> & xrays,
            const std::vector<itk::XRayViewGeometry> &             views)
{
  auto predictor = itk::PriorRefinementGaussianPredictor::New();
  predictor->SetPrior(prior);
  predictor->SetInitialTransform(init);
  o.RefineIterations = 0;
  predictor->SetOptions(o);
  predictor->Predict(xrays, views);
  return predictor;
}
} // namespace

TEST(RadiativeGaussianPredictor, ExtraStartsCaptureALargeRotationAboutTheWorstSeenAxis)
{
  // The start: the truth rotated by 43 deg about the axis normal to both
  // views' rays (a vertebra's axial rotation in AP + lateral views, seen
  // worst) through the vertebra's centroid, and moved by 3 mm. From the
  // initial pose alone stage 1 ends in a local minimum (8 mm off); from the
  // three starts (+-10 deg about that axis) it lands on the vertebra. (On the
  // phantom's vertebra, +-10 mm/deg starts met such a minimum 11 deg off; the
  // smooth test vertebra needs a larger rotation.)
  const auto &                     s = GetScene();
  const auto                       fit = FitRadiativeGaussianPrior(s.Case.CT, s.Case.Labels, 22, FastPrior());
  const auto                       info = GetLabelInfo(s.Case.Labels, 22);
  const auto                       centroid = InvertRigid(s.Truth)->TransformPoint(info.Centroid);
  itk::XRayViewGeometry::PointType c;
  for (int d = 0; d < 3; ++d)
  {
    c[d] = centroid[d];
  }
  auto axis = itk::CrossProduct(s.Views[0].GetSource() - c, s.Views[1].GetSource() - c);
  axis.Normalize();
  itk::Versor<double> versor;
  versor.Set(axis, 43.0 * M_PI / 180.0);
  auto motion = RigidTransformType::New();
  motion->SetCenter(centroid);
  motion->SetMatrix(versor.GetMatrix());
  RigidTransformType::OutputVectorType shift;
  shift[0] = 2.0;
  shift[1] = -2.0;
  shift[2] = 1.0;
  motion->SetTranslation(shift);
  motion->Compose(s.Truth, false); // world -> (moved) world -> CT
  const double treStart = VertebraTRE(motion, s.Truth, s.Case.Labels);
  double       tre[2];
  for (int multi = 0; multi < 2; ++multi)
  {
    itk::PriorRefinementOptions o;
    // The intensity NCC: on this smooth vertebra (few edges) the gradient
    // correlation's basin is narrower than 43 deg even from the best start.
    o.PoseMeasure = "intensity";
    if (!multi)
    {
      o.PoseStartRotationDegrees = 0.0;
      o.PoseStartTranslationMM = 0.0;
      o.PoseRounds = 1;
    }
    else
    {
      o.PoseRounds = 1; // one round of the rotated starts
    }
    const auto predictor = RunStageOne(fit.Gaussians, motion, o, s.XRays, s.Views);
    tre[multi] = VertebraTRE(predictor->GetEstimatedTransform(), s.Truth, s.Case.Labels);
    std::cout << (multi ? "three starts" : "one start") << ": stage-1 TRE " << treStart << " -> " << tre[multi]
              << " mm, loss " << predictor->GetInitialLoss() << " -> " << predictor->GetFinalPoseLoss() << ", "
              << predictor->GetNumberOfEvaluations() << " renders" << std::endl;
  }
  EXPECT_GT(treStart, 20.0);
  EXPECT_GT(tre[0], 3.0);
  EXPECT_LT(tre[1], 1.0);
}

TEST(RadiativeGaussianPredictor, GradientMeasureIgnoresAnatomyThatIsNotTheVertebra)
{
  // The X-rays plus what a patient's show besides the vertebra: dark blobs
  // (bowel gas) and a steep ramp (soft tissue, the body's
  // edge) over the region of interest. Stage 1 from a start 4 deg / 4 mm off:
  // the gradient correlation lands on the vertebra; the intensity NCC, which
  // removes a quadratic background only, is pulled off (by the blobs' edges
  // and the ramp's curvature).
  const auto & s = GetScene();
  const auto   fit = FitRadiativeGaussianPrior(s.Case.CT, s.Case.Labels, 22, FastPrior());
  std::vector<ProjectionImageType::ConstPointer> cluttered;
  for (const auto & x : s.XRays)
  {
    auto       y = ProjectionImageType::New();
    const auto size = x->GetBufferedRegion().GetSize();
    y->SetRegions(size);
    y->CopyInformation(x);
    y->Allocate();
    const float * p = x->GetBufferPointer();
    float *       q = y->GetBufferPointer();
    const double  peak = *std::max_element(p, p + x->GetBufferedRegion().GetNumberOfPixels());
    for (unsigned j = 0; j < size[1]; ++j)
    {
      for (unsigned i = 0; i < size[0]; ++i)
      {
        const double u = double(i) / size[0], v = double(j) / size[1];
        double       clutter = 0.6 * peak * std::pow(u, 3.0); // steep, not quadratic
        for (const auto & blob : { std::array<double, 3>{ 0.35, 0.4, 0.08 },
                                   std::array<double, 3>{ 0.6, 0.55, 0.06 },
                                   std::array<double, 3>{ 0.45, 0.7, 0.1 } })
        {
          const double r = std::hypot(u - blob[0], v - blob[1]) / blob[2];
          clutter -= 0.3 * peak * std::exp(-0.5 * r * r);
        }
        q[j * size[0] + i] = static_cast<float>(p[j * size[0] + i] + clutter);
      }
    }
    cluttered.push_back(y.GetPointer());
  }
  const auto init = Perturbed(s.Truth, 4.0, 4.0);
  double     tre[2];
  for (int m = 0; m < 2; ++m)
  {
    itk::PriorRefinementOptions o;
    o.PoseMeasure = m == 0 ? "gradient" : "intensity";
    const auto predictor = RunStageOne(fit.Gaussians, init, o, cluttered, s.Views);
    tre[m] = VertebraTRE(predictor->GetEstimatedTransform(), s.Truth, s.Case.Labels);
    std::cout << o.PoseMeasure << ": stage-1 TRE " << VertebraTRE(init, s.Truth, s.Case.Labels) << " -> " << tre[m]
              << " mm" << std::endl;
  }
  EXPECT_LT(tre[0], 1.5);
  EXPECT_GT(tre[1], 3.0);
  // An unknown measure is an error.
  auto predictor = itk::PriorRefinementGaussianPredictor::New();
  predictor->SetPrior(fit.Gaussians);
  itk::PriorRefinementOptions o;
  o.PoseMeasure = "mutual-information";
  predictor->SetOptions(o);
  EXPECT_THROW(predictor->Predict(cluttered, s.Views), itk::ExceptionObject);
}

TEST(RadiativeGaussianRegistration, RecoversAKnownPose)
{
  const auto &                s = GetScene();
  GaussianRegistrationOptions options;
  options.PriorFit = FastPrior();
  auto         init = Perturbed(s.Truth, 5.0, 5.0);
  const double treStart = VertebraTRE(init, s.Truth, s.Case.Labels);
  const auto   r = RegisterGaussian(s.Case.CT, s.Case.Labels, 22, s.XRays, s.Views, init, options);
  const double tre = VertebraTRE(r.Transform, s.Truth, s.Case.Labels);
  std::cout << "register-gaussian: TRE " << treStart << " -> " << tre << " mm; N = " << r.NumberOfGaussians
            << ", prior PSNR " << r.PriorPSNR << " SSIM " << r.PriorSSIM << "; pose loss " << r.PoseLossInitial
            << " -> " << r.PoseLossFinal << "; metric " << r.MetricInitial << " -> " << r.MetricFinal
            << "; reconstruction " << r.ReconstructionSeconds << " s + registration " << r.RegistrationSeconds
            << " s; evaluations " << r.Evaluations << "; " << r.StopReason << std::endl;
  EXPECT_GT(treStart, 8.0);
  EXPECT_LT(tre, 1.5);
  EXPECT_LE(r.MetricFinal, r.MetricInitial);
  // Convergence histories: the 3D/3D one continues the reconstruction's
  // evaluation count and ends at the final metric; the reconstruction's has
  // its levels (per round of stage 1 blurred and fine, then stage 2).
  CheckHistory(r.History, r.HistoryLevelStarts, "3D/3D history");
  CheckHistory(r.ReconstructionHistory, r.ReconstructionHistoryLevelStarts, "reconstruction history");
  EXPECT_EQ(r.History.back().second, r.MetricFinal);
  EXPECT_LE(r.History.back().second, r.History.front().second);
  EXPECT_EQ(r.HistoryLevelStarts.size(), 1u);
  EXPECT_EQ(r.ReconstructionHistoryLevelStarts.size(), 2 * options.Reconstruction.PoseRounds + 1);
  EXPECT_GT(r.History.front().first, r.ReconstructionHistory.back().first);
  EXPECT_EQ(r.History.back().first, r.Evaluations); // the route's count includes the final 3D/3D evaluations
  EXPECT_LT(r.PoseLossFinal, r.PoseLossInitial);
  EXPECT_LT(r.ReconstructionHistory[r.ReconstructionHistoryLevelStarts[2] - 1].second, r.PoseLossInitial);
  ASSERT_TRUE(r.Reconstruction);
  EXPECT_GT(r.Reconstruction->GetBufferedRegion().GetNumberOfPixels(), 1000u);
}

TEST(RadiativeGaussianRegistration, BadInputThrows)
{
  const auto &                s = GetScene();
  GaussianRegistrationOptions options;
  options.PriorFit = FastPrior();
  options.PriorFit.Iterations = 5;
  // A view that misses the vertebra.
  itk::XRayViewGeometry::PointType far;
  far[0] = 0;
  far[1] = 0;
  far[2] = 400;
  std::vector<itk::XRayViewGeometry> views = { radgstest::TestView(0, far), s.Views[1] };
  EXPECT_THROW(RegisterGaussian(s.Case.CT, s.Case.Labels, 22, s.XRays, views, s.Truth, options), itk::ExceptionObject);
  // An empty label.
  EXPECT_THROW(RegisterGaussian(s.Case.CT, s.Case.Labels, 21, s.XRays, s.Views, s.Truth, options),
               itk::ExceptionObject);
  // An X-ray of the wrong size, and a missing one.
  auto small = ProjectionImageType::New();
  small->SetRegions(itk::Size<2>{ { 10, 10 } });
  small->Allocate();
  small->FillBuffer(0);
  std::vector<ProjectionImageType::ConstPointer> bad = { small.GetPointer(), s.XRays[1] };
  EXPECT_THROW(RegisterGaussian(s.Case.CT, s.Case.Labels, 22, bad, s.Views, s.Truth, options), itk::ExceptionObject);
  bad.pop_back();
  EXPECT_THROW(RegisterGaussian(s.Case.CT, s.Case.Labels, 22, bad, s.Views, s.Truth, options), itk::ExceptionObject);
  // A NaN in the CT.
  auto ct = CTImageType::New();
  ct->Graft(s.Case.CT);
  auto copy = CTImageType::New();
  copy->SetRegions(s.Case.CT->GetLargestPossibleRegion());
  copy->CopyInformation(s.Case.CT);
  copy->Allocate();
  std::copy(s.Case.CT->GetBufferPointer(),
            s.Case.CT->GetBufferPointer() + s.Case.CT->GetBufferedRegion().GetNumberOfPixels(),
            copy->GetBufferPointer());
  copy->GetBufferPointer()[5] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(RegisterGaussian(copy, s.Case.Labels, 22, s.XRays, s.Views, s.Truth, options), itk::ExceptionObject);
}

TEST(RadiativeGaussianRegistration, Volumes3DRecoversAPoseWhateverTheThreadCount)
{
  // Fixed: an asymmetric Gaussian blob voxelized on a 2 mm world grid; moving:
  // the same blob moved by a known rigid transform, on a finer oblique grid.
  itk::RadiativeGaussianSet        set;
  std::mt19937                     rng(11);
  std::uniform_real_distribution<> u(-1, 1);
  for (int k = 0; k < 25; ++k)
  {
    itk::RadiativeGaussianSet::Gaussian g;
    g.Density = 0.02 + 0.01 * u(rng);
    g.Center = { { 14 * u(rng), 10 * u(rng), 100 + 8 * u(rng) } };
    g.Quaternion = { { 1.0, 0.3 * u(rng), 0.3 * u(rng), 0.3 * u(rng) } };
    g.LogScale = { { std::log(3.0), std::log(2.0), std::log(4.0) } };
    set.AddGaussian(g);
  }
  RigidTransformType::InputPointType c;
  c[0] = 0;
  c[1] = 0;
  c[2] = 100;
  const auto worldToCT = MakeRigidTransform(c, 0.05, -0.08, 0.04, 3.0, -2.0, 1.5);
  const auto fixed = VoxelizeOnBoundingGrid(set, 2.0, 3.0);
  auto       source = itk::RadiativeGaussianSource::New();
  source->SetGaussians(set.Transformed(worldToCT));
  itk::RadiativeGaussianSource::SizeType size = { { 50, 45, 40 } };
  source->SetSize(size);
  itk::RadiativeGaussianSource::SpacingType spacing;
  spacing[0] = 0.9;
  spacing[1] = 0.8;
  spacing[2] = 1.1;
  source->SetSpacing(spacing);
  const auto rot = MakeRigidTransform(c, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0)->GetMatrix();
  source->SetDirection(rot);
  itk::RadiativeGaussianSource::PointType origin;
  for (int d = 0; d < 3; ++d)
  {
    origin[d] = worldToCT->TransformPoint(c)[d];
  }
  for (int d = 0; d < 3; ++d)
  {
    for (int e = 0; e < 3; ++e)
    {
      origin[d] -= rot[d][e] * spacing[e] * 0.5 * (size[e] - 1);
    }
  }
  source->SetOrigin(origin);
  source->Update();
  DensityImageType::Pointer                       moving = source->GetOutput();
  const auto                                      start = Perturbed(worldToCT, 4.0, 3.0);
  const int                                       saved = itk::MultiThreaderBase::GetGlobalDefaultNumberOfThreads();
  std::vector<RigidTransformType::ParametersType> results;
  for (int threads : { 1, 3 })
  {
    itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(threads);
    const auto r = RegisterVolumes3D(fixed, moving, start);
    results.push_back(r.Transform->GetParameters());
    EXPECT_LT(r.MetricFinal, r.MetricInitial);
    CheckHistory(r.History, r.HistoryLevelStarts, "RegisterVolumes3D history");
    EXPECT_EQ(r.History.back().second, r.MetricFinal);
    EXPECT_EQ(r.History.size(), r.Iterations + 1u);
    EXPECT_EQ(r.History.back().first, r.Evaluations);
    EXPECT_GE(r.Evaluations, r.Iterations + 1u);
    // The error at the blob's corners.
    double worst = 0;
    for (int k = 0; k < 8; ++k)
    {
      RigidTransformType::InputPointType p;
      p[0] = (k & 1) ? 15 : -15;
      p[1] = (k & 2) ? 10 : -10;
      p[2] = (k & 4) ? 110 : 90;
      worst = std::max(worst, (r.Transform->TransformPoint(p) - worldToCT->TransformPoint(p)).GetNorm());
    }
    EXPECT_LT(worst, 0.5) << threads << " threads";
  }
  itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(saved);
  for (unsigned k = 0; k < 6; ++k)
  {
    EXPECT_EQ(results[0][k], results[1][k]) << "parameter " << k;
  }
  // Two pyramid levels: one history level each, evaluations cumulative over them.
  Rigid3DRegistrationOptions two;
  two.ShrinkFactors = { 2, 1 };
  two.SmoothingSigmasMM = { 2.0, 0.0 };
  const auto r2 = RegisterVolumes3D(fixed, moving, start, two, 100);
  CheckHistory(r2.History, r2.HistoryLevelStarts, "two-level history");
  ASSERT_EQ(r2.HistoryLevelStarts.size(), 2u);
  EXPECT_GT(r2.HistoryLevelStarts[1], 0u);
  EXPECT_EQ(r2.History.front().first, 101u);
  EXPECT_EQ(r2.History.back().second, r2.MetricFinal);
}

TEST(RadiativeGaussianRegistration, ReconstructionQuality)
{
  // The truth, and an estimate 5 mm off it (a pure translation).
  RigidTransformType::InputPointType c;
  c.Fill(5.0);
  const auto truth = MakeRigidTransform(c, 0.1, 0.2, -0.1, 4.0, 1.0, -2.0);
  auto       shifted = RigidTransformType::New();
  shifted->SetFixedParameters(truth->GetFixedParameters());
  auto p = truth->GetParameters();
  p[3] += 3.0;
  p[5] += 4.0;
  shifted->SetParameters(p);

  // Reconstruction quality: a set voxelized in the world, scored against the same set
  // moved into the CT by the truth, is near perfect; against a wrong truth it is not.
  itk::RadiativeGaussianSet set;
  for (int k = 0; k < 6; ++k)
  {
    itk::RadiativeGaussianSet::Gaussian g;
    g.Density = 0.03;
    g.Center = { { 6.0 * (k % 3), 5.0 * (k / 3), 3.0 * k } };
    g.LogScale = { { std::log(2.5), std::log(2.0), std::log(3.0) } };
    set.AddGaussian(g);
  }
  const auto recon = VoxelizeOnBoundingGrid(set, 1.0, 3.5);
  auto       source = itk::RadiativeGaussianSource::New();
  source->SetGaussians(set.Transformed(truth));
  itk::RadiativeGaussianSource::SizeType vs = { { 60, 60, 60 } };
  source->SetSize(vs);
  itk::RadiativeGaussianSource::PointType org;
  org.Fill(-25.0);
  source->SetOrigin(org);
  source->Update();
  const auto good = ComputeReconstructionQuality(recon, truth, source->GetOutput());
  const auto bad = ComputeReconstructionQuality(recon, shifted, source->GetOutput());
  EXPECT_GT(good.SSIM, 0.99);
  EXPECT_GT(good.PSNR, 35.0);
  EXPECT_LT(bad.SSIM, good.SSIM - 0.03); // mostly empty background keeps SSIM high
  EXPECT_LT(bad.PSNR, good.PSNR - 10.0);
}

TEST(RadiativeGaussianRegistration, PriorCacheFile)
{
  const auto &                s = GetScene();
  GaussianRegistrationOptions options;
  options.PriorFit = FastPrior();
  options.PriorFit.Iterations = 10;
  const std::string file = "radgs_prior_cache_test.radgs";
  std::remove(file.c_str());
  const auto fitted = PrepareGaussianVertebra(s.Case.CT, s.Case.Labels, 22, options, file);
  EXPECT_FALSE(fitted.PriorFromFile);
  ASSERT_TRUE(fitted.Target);
  const auto read = PrepareGaussianVertebra(s.Case.CT, s.Case.Labels, 22, options, file);
  EXPECT_TRUE(read.PriorFromFile);
  ASSERT_EQ(read.Prior.GetParameters().size(), fitted.Prior.GetParameters().size());
  for (size_t k = 0; k < read.Prior.GetParameters().size(); ++k)
  {
    ASSERT_NEAR(read.Prior.GetParameters()[k],
                fitted.Prior.GetParameters()[k],
                1e-12 * (1 + std::abs(fitted.Prior.GetParameters()[k])));
  }
  // A prior of another place (30 mm away) is refused.
  RigidTransformType::InputPointType c;
  c.Fill(0.0);
  fitted.Prior.Transformed(MakeRigidTransform(c, 0, 0, 0, 30.0, 0, 0)).Write(file);
  EXPECT_THROW(PrepareGaussianVertebra(s.Case.CT, s.Case.Labels, 22, options, file), itk::ExceptionObject);
  std::remove(file.c_str());
}

// A thick-voxel CT (3 mm) is resampled (MaximumCTSpacingMM, 1.5 mm) before
// the prior's fit and the 3D/3D target; with 0 it keeps its own grid.
TEST(RadiativeGaussianRegistration, ThickVoxelCTIsResampledForThePriorAndTarget)
{
  const auto                  coarse = radgstest::MakeVertebraCT(3.0);
  GaussianRegistrationOptions options;
  options.PriorFit = FastPrior();
  options.PriorFit.Iterations = 10;
  EXPECT_EQ(options.MaximumCTSpacingMM, 1.5);
  const auto fine = PrepareGaussianVertebra(coarse.CT, coarse.Labels, 22, options);
  options.MaximumCTSpacingMM = 0.0;
  const auto own = PrepareGaussianVertebra(coarse.CT, coarse.Labels, 22, options);
  for (unsigned d = 0; d < 3; ++d)
  {
    EXPECT_DOUBLE_EQ(fine.Target->GetSpacing()[d], 1.5);
    EXPECT_DOUBLE_EQ(own.Target->GetSpacing()[d], 3.0);
  }
  // The same vertebra either way: the priors' centroids within a voxel.
  const auto a = fine.Prior.ComputeCentroid(), b = own.Prior.ComputeCentroid();
  EXPECT_LT(std::hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]), 1.5);
  options.MaximumCTSpacingMM = -1.0;
  EXPECT_THROW(PrepareGaussianVertebra(coarse.CT, coarse.Labels, 22, options), itk::ExceptionObject);
}
