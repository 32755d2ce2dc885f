/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkRadiativeGaussianPredictor.h"
#include "itkRadiativeGaussianImageLosses.h"
#include "itkRadiativeGaussianPriorFit.h"
#include "itkRadiativeGaussianProjector.h"
#include "itkRadiativeGaussianSource.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegRigidPose.h"
#include "itkVersor.h"
#include "itkRadiativeGaussianDetectorImages.h"

#include <chrono>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace itk
{
using namespace radiative_gaussian_detail;

void
PriorRefinementGaussianPredictor::SetPrior(const RadiativeGaussianSet & prior)
{
  m_Prior = prior;
  this->Modified();
}

void
PriorRefinementGaussianPredictor::SetInitialTransform(const TransformType * worldToCT)
{
  m_Initial = TransformType::New();
  if (worldToCT)
  {
    m_Initial->SetFixedParameters(worldToCT->GetFixedParameters());
    m_Initial->SetParameters(worldToCT->GetParameters());
  }
  this->Modified();
}

PriorRefinementGaussianPredictor::TransformType::Pointer
PriorRefinementGaussianPredictor::GetEstimatedTransform() const
{
  if (!m_Pose)
  {
    itkExceptionMacro(<< "GetEstimatedTransform: call Predict() first");
  }
  return spinereg::InvertRigid(m_Pose);
}

namespace
{

// One detector resolution: per view the coarsened view and line-integral
// image, the region of interest (rectangle and mask), the background basis,
// the X-ray with its background projected out, a projector and an upstream image.
struct DetectorLevel
{
  std::vector<XRayViewGeometry>                       Views;
  std::vector<spinereg::ProjectionImageType::Pointer> Images;
  std::vector<Rect>                                   Rects;
  std::vector<std::vector<unsigned char>>             Masks;
  std::vector<std::vector<std::vector<double>>>       Basis;
  std::vector<std::vector<float>>                     Flat;
  // The X-ray's pixel differences and where they are defined (gradient measure).
  std::vector<std::vector<float>>                     DiffX, DiffY;
  std::vector<std::vector<unsigned char>>             MaskX, MaskY;
  std::vector<RadiativeGaussianProjector::Pointer>    Projectors;
  std::vector<spinereg::ProjectionImageType::Pointer> Upstream;
};

// Tiny Adam on a fixed-size vector.
struct PoseAdam
{
  double   m[6]{}, v[6]{};
  unsigned t{ 0 };
  void
  Step(double * x, const double * g, const double * rates)
  {
    ++t;
    const double c1 = 1 - std::pow(0.9, t), c2 = 1 - std::pow(0.999, t);
    for (int k = 0; k < 6; ++k)
    {
      m[k] = 0.9 * m[k] + 0.1 * g[k];
      v[k] = 0.999 * v[k] + 0.001 * g[k] * g[k];
      x[k] -= rates[k] * (m[k] / c1) / (std::sqrt(v[k] / c2) + 1e-12);
    }
  }
};
} // namespace

RadiativeGaussianSet
PriorRefinementGaussianPredictor::Predict(const ImageListType & xrays, const ViewListType & views)
{
  if (m_Prior.Empty())
  {
    itkExceptionMacro(<< "Predict: no prior Gaussian set");
  }
  m_Prior.Validate();
  if (xrays.empty() || xrays.size() != views.size())
  {
    itkExceptionMacro(<< "Predict: need one X-ray per view (got " << xrays.size() << " images, " << views.size()
                      << " views)");
  }
  if (!m_Initial)
  {
    m_Initial = TransformType::New();
  }
  const PriorRefinementOptions & o = m_Options;
  const size_t                   nv = views.size();
  const auto                     predictStart = std::chrono::steady_clock::now();

  // Initial pose: set (CT) -> world = inverse of the initial world -> CT, about the prior's centroid.
  const auto                    c = m_Prior.ComputeCentroid();
  TransformType::InputPointType centre;
  for (int d = 0; d < 3; ++d)
  {
    centre[d] = c[d];
  }
  m_Pose = spinereg::ToRigidTransform(spinereg::InvertRigid(m_Initial), centre);
  std::array<double, 3> roiLo, roiHi;
  m_Prior.Transformed(m_Pose).ComputeBoundingBox(3.0, roiLo, roiHi);
  for (int d = 0; d < 3; ++d)
  {
    roiLo[d] -= o.RoiMarginMM;
    roiHi[d] += o.RoiMarginMM;
  }

  // Detector levels: 0 = about TargetPixelMM (stage 2 and the end of stage 1),
  // 1 = PoseCoarseFactor times coarser (the blurred start of stage 1).
  std::vector<spinereg::ProjectionImageType::Pointer> lineIntegrals(nv);
  for (size_t v = 0; v < nv; ++v)
  {
    views[v].Validate();
    lineIntegrals[v] = ToLineIntegral(xrays[v], views[v]);
  }
  auto makeLevel = [&](unsigned int extra) {
    DetectorLevel L;
    L.Views.resize(nv);
    L.Images.resize(nv);
    L.Rects.resize(nv);
    L.Masks.resize(nv);
    L.Basis.resize(nv);
    L.Flat.resize(nv);
    L.DiffX.resize(nv);
    L.DiffY.resize(nv);
    L.MaskX.resize(nv);
    L.MaskY.resize(nv);
    L.Projectors.resize(nv);
    L.Upstream.resize(nv);
    for (size_t v = 0; v < nv; ++v)
    {
      const double s = std::min(views[v].GetSpacing()[0], views[v].GetSpacing()[1]);
      auto         f = static_cast<unsigned>(std::max(1.0, std::floor(o.TargetPixelMM / s + 1e-9)));
      f = std::max(1u,
                   std::min<unsigned>(
                     f * extra, static_cast<unsigned>(std::min(views[v].GetSize()[0], views[v].GetSize()[1]) / 16)));
      L.Views[v] = CoarsenView(views[v], f);
      L.Images[v] = CoarsenProjection(lineIntegrals[v], f);
      const Rect r = ProjectBox(L.Views[v], roiLo, roiHi);
      if (r.I0 > r.I1 || r.J0 > r.J1 || r.Width() < 8 || r.Height() < 8)
      {
        itkExceptionMacro(<< "view " << v << " misses the vertebra: its region of interest is not on the detector");
      }
      L.Rects[v] = r;
      const int nu = static_cast<int>(L.Views[v].GetSize()[0]);
      L.Masks[v].assign(L.Views[v].GetSize()[0] * L.Views[v].GetSize()[1], 0);
      for (int j = r.J0; j <= r.J1; ++j)
      {
        for (int i = r.I0; i <= r.I1; ++i)
        {
          L.Masks[v][static_cast<size_t>(j) * nu + i] = 1;
        }
      }
      // Background basis, and the X-ray with its smooth background projected out.
      L.Basis[v] = BackgroundBasis(L.Masks[v], nu, r);
      const float * x = L.Images[v]->GetBufferPointer();
      L.Flat[v].assign(x, x + L.Masks[v].size());
      ProjectOut(L.Basis[v], L.Flat[v]);
      const size_t npix = L.Masks[v].size();
      L.DiffX[v].assign(npix, 0.0f);
      L.DiffY[v].assign(npix, 0.0f);
      L.MaskX[v].assign(npix, 0);
      L.MaskY[v].assign(npix, 0);
      PixelDifferences(x, nu, r, L.DiffX[v], L.DiffY[v], &L.MaskX[v], &L.MaskY[v]);
      L.Projectors[v] = RadiativeGaussianProjector::New();
      L.Projectors[v]->SetView(L.Views[v]);
      L.Projectors[v]->SetCutoffSigma(o.CutoffSigma);
      L.Upstream[v] = L.Views[v].AllocateImage();
    }
    return L;
  };
  DetectorLevel fine = makeLevel(1);
  DetectorLevel coarseLevel;
  const bool    useCoarse = o.PoseCoarseFactor > 1 && o.PoseBlurMM > 0;
  if (useCoarse)
  {
    coarseLevel = makeLevel(o.PoseCoarseFactor);
  }
  // Names used by stage 2 (the fine level).
  std::vector<XRayViewGeometry> &                       cviews = fine.Views;
  std::vector<spinereg::ProjectionImageType::Pointer> & cimages = fine.Images;
  std::vector<Rect> &                                   rects = fine.Rects;
  std::vector<std::vector<unsigned char>> &             masks = fine.Masks;
  std::vector<std::vector<std::vector<double>>> &       basis = fine.Basis;
  std::vector<std::vector<float>> &                     flat = fine.Flat;
  std::vector<RadiativeGaussianProjector::Pointer> &    projectors = fine.Projectors;
  std::vector<spinereg::ProjectionImageType::Pointer> & upstream = fine.Upstream;
  m_NumberOfEvaluations = 0;
  m_History.clear();
  m_HistoryLevelStarts.clear();
  int    historyLevel = -1;
  double historyBest = 0.0;
  // One history entry per iteration: renders so far, best loss so far of its level.
  auto record = [&](int level, double loss) {
    if (level != historyLevel)
    {
      m_HistoryLevelStarts.push_back(m_History.size());
      historyLevel = level;
      historyBest = loss;
    }
    historyBest = std::min(historyBest, loss);
    m_History.emplace_back(m_NumberOfEvaluations, historyBest);
    spinereg::ReportProgress(o.Progress,
                             predictStart,
                             level < 2 ? "reconstruction: pose" : "reconstruction: Gaussians",
                             m_NumberOfEvaluations,
                             historyBest,
                             0.0);
  };

  // ---- Stage 1: rigid pose of the whole set against the X-rays.
  const RadiativeGaussianSet blurred = o.PoseBlurMM > 0 ? Blurred(m_Prior, o.PoseBlurMM) : m_Prior;
  std::vector<double>        setGrad, g, gy;
  if (o.PoseMeasure != "gradient" && o.PoseMeasure != "intensity")
  {
    itkExceptionMacro(<< "PoseMeasure must be gradient or intensity, not '" << o.PoseMeasure << "'");
  }
  const bool gradientMeasure = o.PoseMeasure == "gradient";
  auto       nu = [](const DetectorLevel & L, size_t v) { return static_cast<int>(L.Views[v].GetSize()[0]); };
  // The loss (mean 1 - NCC over the views) at the current m_Pose, and its pose gradient when asked.
  auto poseLoss = [&](unsigned it, double * grad, bool recorded = true) {
    const bool                   coarse = 5 * it < 2 * o.PoseIterations;
    const RadiativeGaussianSet & set = coarse ? blurred : m_Prior;
    DetectorLevel &              L = coarse && useCoarse ? coarseLevel : fine;
    double                       loss = 0.0;
    for (int k = 0; k < 6 && grad; ++k)
    {
      grad[k] = 0.0;
    }
    for (size_t v = 0; v < nv; ++v)
    {
      L.Projectors[v]->SetGaussians(set);
      L.Projectors[v]->SetPose(m_Pose);
      auto         r = L.Projectors[v]->Render();
      const size_t n = L.Masks[v].size();
      double       similarity = 0.0;
      if (gradientMeasure)
      {
        std::vector<float> dx(n, 0.0f), dy(n, 0.0f);
        PixelDifferences(r->GetBufferPointer(), nu(L, v), L.Rects[v], dx, dy);
        similarity = 0.5 * (radgs::NormalizedCrossCorrelation(dx.data(), L.DiffX[v].data(), L.MaskX[v].data(), n, &g) +
                            radgs::NormalizedCrossCorrelation(dy.data(), L.DiffY[v].data(), L.MaskY[v].data(), n, &gy));
      }
      else
      {
        std::vector<float> rf(r->GetBufferPointer(), r->GetBufferPointer() + n);
        ProjectOut(L.Basis[v], rf);
        similarity = radgs::NormalizedCrossCorrelation(rf.data(), L.Flat[v].data(), L.Masks[v].data(), n, &g);
        ProjectOut(L.Basis[v], g); // the projection is symmetric: d/dr = P d/d(Pr)
      }
      loss += (1.0 - similarity) / nv;
      ++m_NumberOfEvaluations;
      if (!grad)
      {
        continue;
      }
      float * u = L.Upstream[v]->GetBufferPointer();
      if (gradientMeasure)
      {
        std::fill(u, u + n, 0.0f);
        AddPixelDifferencesAdjoint(g, gy, nu(L, v), L.Rects[v], -0.5 / nv, u);
      }
      else
      {
        for (size_t k = 0; k < n; ++k)
        {
          u[k] = static_cast<float>(-g[k] / nv);
        }
      }
      RadiativeGaussianProjector::PoseGradientType pg;
      L.Projectors[v]->ComputeGradient(L.Upstream[v], setGrad, &pg);
      for (int k = 0; k < 6; ++k)
      {
        grad[k] += pg[k];
      }
    }
    if (recorded)
    {
      record(coarse && o.PoseBlurMM > 0 ? 0 : 1, loss);
    }
    return loss;
  };
  auto setPose = [&](const double * x) {
    auto p = m_Pose->GetParameters();
    for (int k = 0; k < 6; ++k)
    {
      p[k] = x[k];
    }
    m_Pose->SetParameters(p);
  };
  // One Adam step of iteration `it` (cosine-decayed rates).
  auto poseStep = [&](unsigned it, PoseAdam & adam, double * x, const double * grad) {
    const double decay = 0.1 + 0.9 * 0.5 * (1 + std::cos(M_PI * it / std::max(1u, o.PoseIterations)));
    const double rates[6] = { decay * o.PoseRateRotation,    decay * o.PoseRateRotation,
                              decay * o.PoseRateRotation,    decay * o.PoseRateTranslation,
                              decay * o.PoseRateTranslation, decay * o.PoseRateTranslation };
    adam.Step(x, grad, rates);
    setPose(x);
  };

  // A round of stage 1 from `from` (pose parameters): the starts are `from`
  // and, with two or more views, `from` rotated by +-rotationDegrees about the axis seen worst (normal to the first two
  // views' central rays, through the posed prior's centroid: the axial rotation of a vertebra in AP + lateral views),
  // and (withTranslations) moved by
  // +-PoseStartTranslationMM along each world axis. Each runs the first
  // PoseStartIterations iterations; the one with the lowest loss on the final
  // measure (the prior on the fine detector) goes on to PoseIterations.
  const unsigned selectIterations = std::min(o.PoseStartIterations, o.PoseIterations);
  using PoseVector = std::array<double, 6>;
  auto parametersOf = [](const TransformType * T) {
    PoseVector x;
    for (int k = 0; k < 6; ++k)
    {
      x[k] = T->GetParameters()[k];
    }
    return x;
  };
  bool initialLossSet = false;
  auto runRound = [&](const PoseVector & from, double rotationDegrees, bool withTranslations, double & finalLoss) {
    std::vector<PoseVector> starts(1, from);
    setPose(from.data());
    if (nv >= 2 && rotationDegrees > 0 && selectIterations > 0)
    {
      const auto                  w = m_Pose->TransformPoint(centre);
      XRayViewGeometry::PointType cw;
      for (int d = 0; d < 3; ++d)
      {
        cw[d] = w[d];
      }
      const auto   a = views[0].GetSource() - cw, b = views[1].GetSource() - cw;
      auto         axis = CrossProduct(a, b);
      const double norm = axis.GetNorm();
      if (norm > 0.5 * a.GetNorm() * b.GetNorm()) // the views are at least 30 deg apart
      {
        axis /= norm;
        for (double sign : { 1.0, -1.0 })
        {
          Versor<double> versor;
          versor.Set(axis, sign * rotationDegrees * M_PI / 180.0);
          auto candidate = TransformType::New();
          candidate->SetFixedParameters(m_Pose->GetFixedParameters());
          // Rotating about the posed centroid: the rotation matrix is composed,
          // the translation (the centroid's image) kept.
          candidate->SetMatrix(versor.GetMatrix() * m_Pose->GetMatrix(), 1e-6);
          candidate->SetTranslation(m_Pose->GetTranslation());
          starts.push_back(parametersOf(candidate));
        }
      }
    }
    if (withTranslations && o.PoseStartTranslationMM > 0 && selectIterations > 0)
    {
      for (int d = 0; d < 3; ++d)
      {
        for (double sign : { 1.0, -1.0 })
        {
          PoseVector x = from;
          x[3 + d] += sign * o.PoseStartTranslationMM;
          starts.push_back(x);
        }
      }
    }
    PoseVector params = from;
    PoseAdam   adam;
    double     bestStartLoss = std::numeric_limits<double>::infinity();
    for (size_t s = 0; s < starts.size(); ++s)
    {
      PoseVector x = starts[s];
      double     grad[6], loss = 0.0;
      PoseAdam   candidateAdam;
      setPose(x.data());
      for (unsigned it = 0; it < selectIterations; ++it)
      {
        loss = poseLoss(it, grad);
        if (!initialLossSet)
        {
          m_InitialLoss = loss;
          initialLossSet = true;
        }
        poseStep(it, candidateAdam, x.data(), grad);
      }
      if (starts.size() > 1)
      {
        // Judged by the final measure (the prior, unblurred, on the fine detector) at the candidate's pose.
        loss = poseLoss(o.PoseIterations, nullptr, false);
      }
      if (s == 0 || loss < bestStartLoss)
      {
        bestStartLoss = loss;
        params = x;
        adam = candidateAdam;
      }
    }
    setPose(params.data());
    for (unsigned it = selectIterations; it <= o.PoseIterations; ++it)
    {
      double       grad[6];
      const double loss = poseLoss(it, it == o.PoseIterations ? nullptr : grad);
      if (!initialLossSet)
      {
        m_InitialLoss = loss;
        initialLossSet = true;
      }
      finalLoss = loss;
      if (it == o.PoseIterations)
      {
        break;
      }
      poseStep(it, adam, params.data(), grad);
    }
    return params;
  };
  // Round 1 from the initial pose with every start; round r (r = 2, 3, ...)
  // from the best pose so far with the starts rotated by +-r
  // PoseStartRotationDegrees only (a rotation local optimum 15-25 deg from the
  // truth, which one round's +-10 deg starts missed on a synthetic spine),
  // taken only with a lower final loss.
  PoseVector best = runRound(parametersOf(m_Pose), o.PoseStartRotationDegrees, true, m_FinalPoseLoss);
  const bool rotatedStarts = nv >= 2 && o.PoseStartRotationDegrees > 0 && selectIterations > 0;
  for (unsigned round = 1; rotatedStarts && round < o.PoseRounds; ++round)
  {
    double           loss = 0.0;
    const PoseVector x = runRound(best, (round + 1) * o.PoseStartRotationDegrees, false, loss);
    if (loss < m_FinalPoseLoss)
    {
      m_FinalPoseLoss = loss;
      best = x;
    }
  }
  setPose(best.data());

  // ---- Stage 2: every Gaussian parameter, in world coordinates.
  RadiativeGaussianSet            world = m_Prior.Transformed(m_Pose);
  const RadiativeGaussianSet      reference = world;
  auto                            identity = TransformType::New();
  std::vector<std::vector<float>> targets(nv);
  for (size_t v = 0; v < nv; ++v)
  {
    projectors[v]->SetPose(identity);
    projectors[v]->SetGaussians(world);
    auto         r = projectors[v]->Render();
    const size_t n = masks[v].size();
    // Least squares X-ray ~ gain * render + quadratic background inside the ROI;
    // the target is the X-ray with that background removed, in the render's units.
    std::vector<double> rp(r->GetBufferPointer(), r->GetBufferPointer() + n);
    ProjectOut(basis[v], rp);
    double rr = 0, rx = 0;
    for (size_t k = 0; k < n; ++k)
    {
      if (masks[v][k])
      {
        rr += rp[k] * rp[k];
        rx += rp[k] * flat[v][k];
      }
    }
    const double gain = rr > 0 ? rx / rr : 0.0;
    // background = Q Q^T (x - gain r)
    std::vector<double> bg(n);
    for (size_t k = 0; k < n; ++k)
    {
      bg[k] = cimages[v]->GetBufferPointer()[k] - gain * r->GetBufferPointer()[k];
    }
    std::vector<double> res = bg;
    ProjectOut(basis[v], res); // res = P(x - gain r)
    targets[v].assign(n, 0.0f);
    for (size_t k = 0; k < n; ++k)
    {
      const double background = bg[k] - res[k];
      targets[v][k] = gain > 1e-6 ? static_cast<float>((cimages[v]->GetBufferPointer()[k] - background) / gain)
                                  : r->GetBufferPointer()[k]; // no usable contrast: keep the render
    }
  }
  // TV grid: axis-aligned box around the set.
  auto tvSource = RadiativeGaussianSource::New();
  {
    std::array<double, 3> lo, hi;
    world.ComputeBoundingBox(2.0, lo, hi);
    RadiativeGaussianSource::SizeType    size;
    RadiativeGaussianSource::SpacingType sp;
    RadiativeGaussianSource::PointType   org;
    for (int d = 0; d < 3; ++d)
    {
      sp[d] = o.TVGridSpacing;
      size[d] = static_cast<SizeValueType>(std::ceil((hi[d] - lo[d]) / sp[d])) + 1;
      org[d] = lo[d];
    }
    tvSource->SetSize(size);
    tvSource->SetSpacing(sp);
    tvSource->SetOrigin(org);
    tvSource->SetCutoffSigma(o.CutoffSigma);
  }
  double meanDensity = 0;
  for (unsigned i = 0; i < reference.GetNumberOfGaussians(); ++i)
  {
    meanDensity += reference.GetGaussianParameters(i)[0] / reference.GetNumberOfGaussians();
  }
  meanDensity = std::max(meanDensity, 1e-6);
  spinereg::RadiativeGaussianAdam adam2(world.GetParameters().size(),
                                        o.RefineRateDensity,
                                        o.RefineRateCenter,
                                        o.RefineRateQuaternion,
                                        o.RefineRateLogScale);
  std::vector<double>             total;
  m_FinalRefineLoss = 0.0;
  for (unsigned it = 0; it <= o.RefineIterations; ++it)
  {
    const bool last = it == o.RefineIterations;
    total.assign(world.GetParameters().size(), 0.0);
    double loss = 0.0, ssimSum = 0.0;
    for (size_t v = 0; v < nv; ++v)
    {
      projectors[v]->SetGaussians(world);
      auto r = projectors[v]->Render();
      ++m_NumberOfEvaluations;
      const Rect &       R = rects[v];
      const int          nu = static_cast<int>(cviews[v].GetSize()[0]);
      const int          w = R.Width(), h = R.Height();
      std::vector<float> rc(static_cast<size_t>(w) * h), tc(rc.size());
      float              tmin = std::numeric_limits<float>::infinity(), tmax = -tmin;
      for (int j = 0; j < h; ++j)
      {
        for (int i = 0; i < w; ++i)
        {
          const size_t k = static_cast<size_t>(R.J0 + j) * nu + R.I0 + i;
          rc[static_cast<size_t>(j) * w + i] = r->GetBufferPointer()[k];
          tc[static_cast<size_t>(j) * w + i] = targets[v][k];
          tmin = std::min(tmin, targets[v][k]);
          tmax = std::max(tmax, targets[v][k]);
        }
      }
      std::vector<double> gl1, gss;
      const double        l1 = radgs::MeanAbsoluteError(rc.data(), tc.data(), nullptr, rc.size(), &gl1);
      const double        ssim =
        radgs::SSIM(rc.data(), tc.data(), { { w, h, 1 } }, 3, std::max(1e-6, static_cast<double>(tmax - tmin)), &gss);
      ssimSum += ssim / nv;
      loss += ((1 - o.SSIMWeight) * l1 + o.SSIMWeight * (1 - ssim)) / nv;
      if (last)
      {
        continue;
      }
      float * u = upstream[v]->GetBufferPointer();
      std::fill(u, u + upstream[v]->GetBufferedRegion().GetNumberOfPixels(), 0.0f);
      for (int j = 0; j < h; ++j)
      {
        for (int i = 0; i < w; ++i)
        {
          const size_t q = static_cast<size_t>(j) * w + i;
          u[static_cast<size_t>(R.J0 + j) * nu + R.I0 + i] =
            static_cast<float>(((1 - o.SSIMWeight) * gl1[q] - o.SSIMWeight * gss[q]) / nv);
        }
      }
      projectors[v]->ComputeGradient(upstream[v], setGrad, nullptr);
      for (size_t k = 0; k < total.size(); ++k)
      {
        total[k] += setGrad[k];
      }
    }
    if (o.TVWeight > 0)
    {
      tvSource->SetGaussians(world);
      tvSource->Update();
      auto                vol = tvSource->GetOutput();
      const auto          sz = vol->GetBufferedRegion().GetSize();
      const radgs::Dims   dims = { { static_cast<int>(sz[0]), static_cast<int>(sz[1]), static_cast<int>(sz[2]) } };
      std::vector<double> gtv;
      const double        tv = radgs::TotalVariation(
        vol->GetBufferPointer(), dims, { { o.TVGridSpacing, o.TVGridSpacing, o.TVGridSpacing } }, 1e-4, &gtv);
      loss += o.TVWeight * tv;
      if (!last)
      {
        auto up = spinereg::DensityImageType::New();
        up->CopyInformation(vol);
        up->SetRegions(sz);
        up->Allocate();
        for (size_t k = 0; k < gtv.size(); ++k)
        {
          up->GetBufferPointer()[k] = static_cast<float>(o.TVWeight * gtv[k]);
        }
        tvSource->ComputeGradient(up, setGrad);
        for (size_t k = 0; k < total.size(); ++k)
        {
          total[k] += setGrad[k];
        }
      }
    }
    if (o.PriorWeight > 0)
    {
      const unsigned ng = world.GetNumberOfGaussians();
      for (size_t k = 0; k < total.size(); ++k)
      {
        const unsigned j = k % RadiativeGaussianSet::ParametersPerGaussian;
        const double   scale = j == 0 ? 1.0 / (meanDensity * meanDensity) : 1.0;
        const double   d = world.GetParameters()[k] - reference.GetParameters()[k];
        loss += o.PriorWeight * 0.5 * scale * d * d / ng;
        total[k] += o.PriorWeight * scale * d / ng;
      }
    }
    m_FinalRefineLoss = loss;
    m_FinalProjectionSSIM = ssimSum;
    record(2, loss);
    if (last)
    {
      break;
    }
    adam2.Step(world.GetParameters(), total);
  }
  world.NormalizeQuaternions();
  world.Validate();
  return world;
}

void
PriorRefinementGaussianPredictor::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Prior: " << m_Prior.GetNumberOfGaussians() << " Gaussians" << std::endl;
  os << indent << "PoseIterations: " << m_Options.PoseIterations << std::endl;
  os << indent << "PoseMeasure: " << m_Options.PoseMeasure << std::endl;
  os << indent << "PoseCoarseFactor: " << m_Options.PoseCoarseFactor << std::endl;
  os << indent << "PoseStartRotationDegrees: " << m_Options.PoseStartRotationDegrees << std::endl;
  os << indent << "PoseStartTranslationMM: " << m_Options.PoseStartTranslationMM << std::endl;
  os << indent << "PoseRounds: " << m_Options.PoseRounds << std::endl;
  os << indent << "PoseStartIterations: " << m_Options.PoseStartIterations << std::endl;
  os << indent << "RefineIterations: " << m_Options.RefineIterations << std::endl;
  os << indent << "InitialLoss: " << m_InitialLoss << std::endl;
  os << indent << "FinalPoseLoss: " << m_FinalPoseLoss << std::endl;
  os << indent << "FinalRefineLoss: " << m_FinalRefineLoss << std::endl;
  os << indent << "NumberOfEvaluations: " << m_NumberOfEvaluations << std::endl;
}
} // namespace itk
