/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkLC2Metric.h"
#include "itkLC2Moments.h"
#include "itkPatchLC2.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegUltrasoundRegistration.h"
#include "itkUltrasoundSimulationFilter.h"

#include "itkEuler3DTransform.h"
#include "itkImageRegionIteratorWithIndex.h"
#include "itkLinearInterpolateImageFunction.h"
#include "itkTranslationTransform.h"

#include <gtest/gtest.h>
#include <Eigen/Dense>

#include <array>
#include <algorithm>
#include <cmath>
#include <random>

namespace
{
using itk::spinereg::CTImageType;
using itk::spinereg::UltrasoundImageType;
using VectorType = itk::Vector<double, 3>;
using PointType = itk::Point<double, 3>;

VectorType
Vec(double x, double y, double z)
{
  VectorType v;
  v[0] = x;
  v[1] = y;
  v[2] = z;
  return v;
}

template <typename TImage>
typename TImage::Pointer
MakeImage(unsigned nx, unsigned ny, unsigned nz, double spacing, typename TImage::PixelType value)
{
  auto                        img = TImage::New();
  typename TImage::RegionType region;
  typename TImage::SizeType   size = { { nx, ny, nz } };
  region.SetSize(size);
  img->SetRegions(region);
  typename TImage::SpacingType sp;
  sp.Fill(spacing);
  img->SetSpacing(sp);
  img->Allocate();
  img->FillBuffer(value);
  return img;
}

/** Soft tissue (0 HU) above z = zStep, `below` HU from zStep on (index units). */
CTImageType::Pointer
MakeSlab(unsigned n, unsigned nz, unsigned zStep, float below)
{
  auto ct = MakeImage<CTImageType>(n, n, nz, 1.0, 0.0f);
  for (itk::ImageRegionIteratorWithIndex<CTImageType> it(ct, ct->GetBufferedRegion()); !it.IsAtEnd(); ++it)
  {
    if (it.GetIndex()[2] >= static_cast<long>(zStep))
    {
      it.Set(below);
    }
  }
  return ct;
}

itk::UltrasoundSimulationFilter::Pointer
Simulate(const CTImageType * ct, const itk::ImageBase<3> * grid, const VectorType & beam)
{
  auto f = itk::UltrasoundSimulationFilter::New();
  f->SetInput(ct);
  f->SetReferenceImage(grid);
  f->SetBeamDirection(beam);
  f->Update();
  return f;
}

float
At(itk::Image<float, 3> * img, long i, long j, long k)
{
  return img->GetPixel({ { i, j, k } });
}
unsigned
At(itk::Image<unsigned char, 3> * img, long i, long j, long k)
{
  return img->GetPixel({ { i, j, k } });
}

double
LogCompress(double r)
{
  return std::log1p(30.0 * r) / std::log1p(30.0);
}

/** A small "posterior spine" CT: soft tissue with a smooth HU variation and
 * three vertebra-like bone blocks with spinous processes and laminae at
 * different depths (beam along +z), so that every rigid motion changes the
 * simulation. Labels 20..22 per block. */
struct SpineScene
{
  CTImageType::Pointer                   CT;
  itk::spinereg::LabelImageType::Pointer Labels;
};

SpineScene
MakeSpineScene()
{
  SpineScene s;
  s.CT = MakeImage<CTImageType>(90, 100, 70, 1.0, 0.0f);
  s.Labels = MakeImage<itk::spinereg::LabelImageType>(90, 100, 70, 1.0, 0);
  for (itk::ImageRegionIteratorWithIndex<CTImageType> it(s.CT, s.CT->GetBufferedRegion()); !it.IsAtEnd(); ++it)
  {
    const auto   idx = it.GetIndex();
    const double x = idx[0], y = idx[1], z = idx[2];
    double       hu = 30.0 + 25.0 * std::sin(0.11 * x + 0.05 * z) * std::cos(0.07 * y);
    if (z < 12)
    {
      hu = -90.0; // fat under the skin
    }
    int label = 0;
    for (int v = 0; v < 3; ++v)
    {
      const double yc = 20.0 + 30.0 * v;
      // vertebral body (deep), lamina (middle), spinous process (shallow ridge)
      const bool body = std::abs(x - 45) < 16 && std::abs(y - yc) < 11 && z > 48 && z < 66;
      const bool lamina =
        std::abs(x - 45) < 14 - 0.3 * (z - 30) && std::abs(y - yc) < 8 && z > 30 + 0.25 * std::abs(x - 45) && z < 40;
      const bool spinous = std::abs(x - 45) < 3 && std::abs(y - yc + 2) < 6 && z > 18 + 2.0 * v && z <= 34;
      const bool transverse = std::abs(x - 45) < 30 && std::abs(x - 45) > 14 && std::abs(y - yc) < 4 &&
                              z > 38 + 0.2 * std::abs(x - 45) && z < 46;
      if (body || lamina || spinous || transverse)
      {
        hu = 700.0 + 300.0 * (body ? 0.5 : 1.0);
        label = 20 + v;
      }
    }
    it.Set(static_cast<float>(hu));
    s.Labels->SetPixel(idx, static_cast<unsigned char>(label));
  }
  return s;
}

/** A deliberately different ultrasound model for the registration test: the
 * first bone hit along each line (+z) at the true pose gives a bright band
 * blurred over ~1.5 mm, weighted by how much the surface faces the probe; an
 * acoustic shadow (dark, noisy) below it; multiplicative speckle elsewhere
 * with an echogenicity from the tissue. */
UltrasoundImageType::Pointer
MakeUltrasoundLike(const CTImageType * ct, const itk::Transform<double, 3, 3> * truth, unsigned seed)
{
  auto      us = MakeImage<UltrasoundImageType>(70, 84, 56, 1.0, 0.0f);
  PointType origin;
  origin[0] = 10.0;
  origin[1] = 8.0;
  origin[2] = 4.0;
  us->SetOrigin(origin);
  std::mt19937                     rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  const auto                       size = us->GetBufferedRegion().GetSize();
  auto                             sampleHU = [&](const PointType & p) {
    itk::ContinuousIndex<double, 3> ci;
    if (!ct->TransformPhysicalPointToContinuousIndex(p, ci))
    {
      return 0.0;
    }
    itk::Index<3> idx;
    for (unsigned d = 0; d < 3; ++d)
    {
      idx[d] = static_cast<long>(std::floor(ci[d] + 0.5));
    }
    return static_cast<double>(ct->GetPixel(idx));
  };
  for (unsigned j = 0; j < size[1]; ++j)
  {
    for (unsigned i = 0; i < size[0]; ++i)
    {
      int    hit = -1;
      double facing = 1.0;
      for (unsigned k = 0; k < size[2]; ++k)
      {
        PointType p;
        us->TransformIndexToPhysicalPoint({ { i, j, k } }, p);
        if (sampleHU(truth->TransformPoint(p)) > 400.0)
        {
          hit = static_cast<int>(k);
          // facing: compare the hit depth with the neighbouring lines'.
          auto depthAt = [&](int di, int dj) {
            for (unsigned kk = 0; kk < size[2]; ++kk)
            {
              PointType q;
              us->TransformIndexToPhysicalPoint({ { static_cast<long>(i) + di, static_cast<long>(j) + dj, kk } }, q);
              if (sampleHU(truth->TransformPoint(q)) > 400.0)
              {
                return static_cast<double>(kk);
              }
            }
            return static_cast<double>(size[2]);
          };
          const double gx = 0.5 * (depthAt(1, 0) - depthAt(-1, 0));
          const double gy = 0.5 * (depthAt(0, 1) - depthAt(0, -1));
          facing = 1.0 / std::sqrt(1.0 + gx * gx + gy * gy);
          break;
        }
      }
      for (unsigned k = 0; k < size[2]; ++k)
      {
        PointType p;
        us->TransformIndexToPhysicalPoint({ { i, j, k } }, p);
        const double hu = sampleHU(truth->TransformPoint(p));
        double       v;
        const double speckle = std::abs(1.0 + 0.45 * noise(rng));
        if (hit >= 0 && static_cast<int>(k) > hit + 1)
        {
          v = 8.0 + 3.0 * std::abs(noise(rng)); // shadow
        }
        else
        {
          v = (45.0 + 0.25 * hu) * speckle * (1.0 - 0.004 * k); // tissue with depth attenuation
        }
        if (hit >= 0)
        {
          const double d = (static_cast<double>(k) - hit) / 1.5;
          v += 180.0 * facing * std::exp(-0.5 * d * d);
        }
        us->SetPixel({ { i, j, k } }, static_cast<float>(std::min(255.0, std::max(0.0, v))));
      }
    }
  }
  return us;
}
} // namespace

// --- Simulation -----------------------------------------------------------------------

TEST(UltrasoundSimulation, FlatBoneSlabReflectsThenOccludes)
{
  auto ct = MakeSlab(16, 40, 20, 1000.0f);
  auto f = Simulate(ct, ct, Vec(0, 0, 1));
  auto R = f->GetReflectionOutput();
  auto L = f->GetLabelOutput();
  // k = 19 (last soft voxel): central difference (1000 - 0) / 2 = 500 HU/mm >= tau, but on the soft side of
  // the edge: an ordinary (strong) reflection r = 500^2 / (2 * 1024)^2. k = 20 (first bone voxel): the
  // interface, R = the beam left after k = 19.
  const double r19 = 500.0 * 500.0 / (4.0 * 1024.0 * 1024.0);
  for (long i : { 3L, 8L, 12L })
  {
    for (long k = 0; k < 40; ++k)
    {
      const unsigned c = At(L, i, i, k);
      if (k < 19)
      {
        EXPECT_EQ(c, itk::spinereg::UltrasoundNormal) << k;
        EXPECT_NEAR(At(R, i, i, k), 0.0, 1e-7) << k;
      }
      else if (k == 19)
      {
        EXPECT_EQ(c, itk::spinereg::UltrasoundNormal);
        EXPECT_NEAR(At(R, i, i, k), LogCompress(r19), 1e-6);
      }
      else if (k == 20)
      {
        EXPECT_EQ(c, itk::spinereg::UltrasoundBoneInterface);
        EXPECT_NEAR(At(R, i, i, k), LogCompress(1.0 - r19), 1e-6);
      }
      else
      {
        EXPECT_EQ(c, itk::spinereg::UltrasoundOccluded) << k;
        EXPECT_EQ(At(R, i, i, k), 0.0f) << k;
      }
    }
  }
  // Mapped CT: 1.36 HU - 1429.
  EXPECT_NEAR(At(f->GetMappedCTOutput(), 5, 5, 2), -1429.0, 1e-3);
  EXPECT_NEAR(At(f->GetMappedCTOutput(), 5, 5, 30), 1.36 * 1000 - 1429.0, 1e-2);
}

TEST(UltrasoundSimulation, AnalyticReflectionForASmallStep)
{
  // Step of 200 HU: |grad| = 100 HU/mm at k = 19 and 20, below tau.
  auto         ct = MakeSlab(12, 40, 20, 200.0f);
  auto         f = Simulate(ct, ct, Vec(0, 0, 1));
  auto         R = f->GetReflectionOutput();
  const double r19 = 100.0 * 100.0 / (4.0 * 1024.0 * 1024.0);
  const double t19 = 1.0 - r19;
  const double r20 = 100.0 * 100.0 / (4.0 * 1224.0 * 1224.0);
  EXPECT_NEAR(At(R, 6, 6, 19), LogCompress(r19), 1e-6);
  EXPECT_NEAR(At(R, 6, 6, 20), LogCompress(t19 * r20), 1e-6);
  EXPECT_NEAR(At(R, 6, 6, 25), 0.0, 1e-7);
  EXPECT_EQ(At(f->GetLabelOutput(), 6, 6, 30), itk::spinereg::UltrasoundNormal);

  // An oblique linear beam (30 degrees): the reflection scales with d . grad mu.
  const double th = 30.0 * itk::Math::pi / 180.0;
  auto         fo = Simulate(ct, ct, Vec(0, std::sin(th), std::cos(th)));
  EXPECT_NEAR(At(fo->GetReflectionOutput(), 6, 8, 19), LogCompress(std::cos(th) * r19), 1e-5);

  // A surface facing away from the probe reflects nothing back.
  auto fb = Simulate(ct, ct, Vec(0, 0, -1));
  EXPECT_NEAR(At(fb->GetReflectionOutput(), 6, 6, 19), 0.0, 1e-7);
  EXPECT_NEAR(At(fb->GetReflectionOutput(), 6, 6, 20), 0.0, 1e-7);
}

TEST(UltrasoundSimulation, ObliqueBeamShadowsFollowTheBeam)
{
  auto         ct = MakeSlab(40, 40, 20, 1000.0f);
  const double th = 40.0 * itk::Math::pi / 180.0;
  auto         f = Simulate(ct, ct, Vec(std::sin(th), 0, std::cos(th)));
  auto         L = f->GetLabelOutput();
  // The interface is still found, and what lies behind it along the beam is occluded.
  EXPECT_EQ(At(L, 30, 20, 19), itk::spinereg::UltrasoundNormal);
  EXPECT_EQ(At(L, 30, 20, 20), itk::spinereg::UltrasoundBoneInterface);
  EXPECT_EQ(At(L, 30, 20, 25), itk::spinereg::UltrasoundOccluded);
  // A voxel below the slab whose beam entered through the grid's side face below the slab
  // (x - (k - 19) tan(th) < 0) is not behind the interface.
  EXPECT_EQ(At(L, 2, 20, 35), itk::spinereg::UltrasoundNormal);
}

TEST(UltrasoundSimulation, HonoursDirectionAndTransform)
{
  // Same slab seen through an ultrasound grid whose axes are permuted and flipped
  // (direction matrix) and shifted by a translation transform: the interface is
  // where physics puts it, whatever the grid's index order.
  auto                               ct = MakeSlab(30, 30, 15, 1000.0f);
  auto                               us = MakeImage<UltrasoundImageType>(20, 20, 20, 1.0, 0.0f);
  UltrasoundImageType::DirectionType D;
  D.Fill(0.0);
  D(0, 1) = 1.0; // index j -> +x
  D(1, 2) = 1.0; // index k -> +y
  D(2, 0) = 1.0; // index i -> +z (the beam)
  us->SetDirection(D);
  PointType o;
  o[0] = 5.0;
  o[1] = 5.0;
  o[2] = 0.0;
  us->SetOrigin(o);
  auto t = itk::TranslationTransform<double, 3>::New();
  t->SetOffset(Vec(0, 0, 3.0)); // p_ct = p_us + 3 z: the slab appears 3 mm shallower
  auto f = itk::UltrasoundSimulationFilter::New();
  f->SetInput(ct);
  f->SetReferenceImage(us);
  f->SetTransform(t);
  f->SetBeamDirection(Vec(0, 0, 2.0)); // not normalised on purpose
  f->Update();
  auto L = f->GetLabelOutput();
  // First bone voxel of the CT z = 15 -> ultrasound z = 12 -> index i = 12 (the bone side of the edge).
  EXPECT_EQ(At(L, 11, 7, 9), itk::spinereg::UltrasoundNormal);
  EXPECT_EQ(At(L, 12, 7, 9), itk::spinereg::UltrasoundBoneInterface);
  EXPECT_EQ(At(L, 13, 7, 9), itk::spinereg::UltrasoundOccluded);
  EXPECT_EQ(L->GetDirection(), D);
}

TEST(UltrasoundSimulation, CurvilinearFan)
{
  auto                                   ct = MakeSlab(41, 41, 40, 1000.0f);
  itk::spinereg::UltrasoundProbeGeometry probe;
  probe.Type = itk::spinereg::UltrasoundProbeGeometry::ProbeType::Curvilinear;
  probe.Apex[0] = 20.0;
  probe.Apex[1] = 20.0;
  probe.Apex[2] = -20.0;
  probe.Axis = Vec(0, 0, 1);
  probe.LateralDirection = Vec(1, 0, 0);
  probe.LateralHalfAngle = 0.4;
  probe.ElevationHalfAngle = 0.4;
  probe.MaximumDepth = 100.0;
  // Bone from z = 30 on.
  auto slab = MakeSlab(41, 41, 40, 0.0f);
  for (itk::ImageRegionIteratorWithIndex<CTImageType> it(slab, slab->GetBufferedRegion()); !it.IsAtEnd(); ++it)
  {
    it.Set(it.GetIndex()[2] >= 30 ? 1000.0f : 0.0f);
  }
  auto f = itk::UltrasoundSimulationFilter::New();
  f->SetInput(slab);
  f->SetReferenceImage(slab);
  f->SetProbeGeometry(probe);
  f->Update();
  auto L = f->GetLabelOutput();
  // The interface is the bone's first voxel (z = 30); the voxel before reflects 500^2 / (2 1024)^2.
  const double r29 = 500.0 * 500.0 / (4.0 * 1024.0 * 1024.0);
  EXPECT_EQ(At(L, 20, 20, 29), itk::spinereg::UltrasoundNormal);
  EXPECT_EQ(At(L, 20, 20, 30), itk::spinereg::UltrasoundBoneInterface);
  EXPECT_EQ(At(L, 20, 20, 35), itk::spinereg::UltrasoundOccluded);
  EXPECT_NEAR(At(f->GetReflectionOutput(), 20, 20, 30), LogCompress(1.0 - r29), 1e-5);
  // Off-axis in the fan: shadow still behind the interface.
  EXPECT_EQ(At(L, 30, 20, 36), itk::spinereg::UltrasoundOccluded);
  // Outside the fan's angle: not simulated.
  EXPECT_EQ(At(L, 0, 0, 5), itk::spinereg::UltrasoundOutside);
  EXPECT_EQ(At(L, 40, 20, 10), itk::spinereg::UltrasoundOutside);
  (void)ct;
}

TEST(UltrasoundSimulation, ThreadCountDoesNotChangeTheResult)
{
  auto scene = MakeSpineScene();
  auto us = MakeImage<UltrasoundImageType>(50, 60, 40, 1.3, 0.0f);
  auto t = itk::Euler3DTransform<double>::New();
  t->SetRotation(0.1, -0.05, 0.2);
  t->SetTranslation(Vec(5, 3, 2));
  std::vector<float> ref;
  for (unsigned threads : { 1u, 2u, 3u })
  {
    auto f = itk::UltrasoundSimulationFilter::New();
    f->SetInput(scene.CT);
    f->SetReferenceImage(us);
    f->SetTransform(t);
    f->SetBeamDirection(Vec(0.2, 0.1, 1.0));
    f->SetNumberOfWorkUnits(threads);
    f->GetMultiThreader()->SetMaximumNumberOfThreads(threads);
    f->Update();
    const float * p = f->GetReflectionOutput()->GetBufferPointer();
    const auto    n = f->GetReflectionOutput()->GetBufferedRegion().GetNumberOfPixels();
    if (ref.empty())
    {
      ref.assign(p, p + n);
      double sum = 0.0;
      for (float v : ref)
      {
        sum += v;
      }
      EXPECT_GT(sum, 1.0);
    }
    else
    {
      for (size_t v = 0; v < n; ++v)
      {
        ASSERT_EQ(p[v], ref[v]) << "threads " << threads << " voxel " << v;
      }
    }
  }
}

TEST(UltrasoundSimulation, BadInput)
{
  auto ct = MakeSlab(10, 10, 5, 1000.0f);
  auto f = itk::UltrasoundSimulationFilter::New();
  f->SetInput(ct);
  f->SetReferenceImage(ct);
  f->SetBeamDirection(Vec(0, 0, 0));
  EXPECT_THROW(f->Update(), itk::ExceptionObject);
  f->SetBeamDirection(Vec(0, 0, std::nan("")));
  EXPECT_THROW(f->Update(), itk::ExceptionObject);
  f->SetBeamDirection(Vec(0, 0, 1));
  ct->SetPixel({ { 1, 1, 1 } }, std::nanf(""));
  ct->Modified();
  EXPECT_THROW(f->Update(), itk::ExceptionObject);
}

// --- LC2 ----------------------------------------------------------------------------

TEST(LC2, ExactLinearCombinationGivesOneAndRecoversCoefficients)
{
  std::mt19937                           rng(7);
  std::uniform_real_distribution<double> up(-1500.0, 100.0), ur(0.0, 1.0);
  for (const auto & abg :
       std::vector<std::array<double, 3>>{ { 0.05, 80.0, 120.0 }, { -0.2, 3.0, -7.0 }, { 1e-3, -40.0, 0.5 } })
  {
    itk::spinereg::LC2Moments m;
    double                    uMax = -1e300;
    std::vector<double>       us;
    for (int i = 0; i < 2000; ++i)
    {
      const double p = up(rng), r = ur(rng);
      const double u = abg[0] * p + abg[1] * r + abg[2];
      m.AddFit(p, r, u);
      uMax = std::max(uMax, u);
    }
    const double psi = 3.25;
    for (int i = 0; i < 300; ++i)
    {
      m.AddOccluded(psi);
    }
    for (int i = 0; i < 50; ++i)
    {
      m.AddBone(uMax + 1.0);
    }
    const auto res = itk::spinereg::ComputeLC2FromMoments(m, uMax + 1.0);
    ASSERT_TRUE(res.Valid);
    EXPECT_NEAR(res.LC2, 1.0, 1e-9);
    EXPECT_NEAR(res.Alpha, abg[0], 1e-7 * std::max(1.0, std::abs(abg[0])));
    EXPECT_NEAR(res.Beta, abg[1], 1e-6 * std::max(1.0, std::abs(abg[1])));
    EXPECT_NEAR(res.Gamma, abg[2], 1e-5 * std::max(1.0, std::abs(abg[2])));
    EXPECT_NEAR(res.Psi, psi, 1e-12);
    EXPECT_EQ(res.Rank, 3);
  }
}

TEST(LC2, KnownLeastSquaresSolutionWithNoise)
{
  // Against an independent solve of the same problem.
  std::mt19937                       rng(3);
  std::normal_distribution<double>   n(0.0, 1.0);
  itk::spinereg::LC2Moments          m;
  std::vector<std::array<double, 3>> rows;
  std::vector<double>                u;
  for (int i = 0; i < 500; ++i)
  {
    const double p = 100.0 * n(rng) - 1400.0, r = std::abs(n(rng));
    const double v = 0.1 * p + 20.0 * r + 150.0 + 5.0 * n(rng);
    m.AddFit(p, r, v);
    rows.push_back({ p, r, 1.0 });
    u.push_back(v);
  }
  // Normal equations by hand (long double).
  long double A[3][3] = {}, b[3] = {};
  for (size_t i = 0; i < rows.size(); ++i)
  {
    for (int a = 0; a < 3; ++a)
    {
      b[a] += rows[i][a] * u[i];
      for (int c = 0; c < 3; ++c)
      {
        A[a][c] += rows[i][a] * rows[i][c];
      }
    }
  }
  // Cramer's rule.
  auto det3 = [](long double M[3][3]) {
    return M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) - M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
           M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0]);
  };
  const long double D = det3(A);
  double            x[3];
  for (int c = 0; c < 3; ++c)
  {
    long double Mc[3][3];
    for (int a = 0; a < 3; ++a)
      for (int e = 0; e < 3; ++e)
        Mc[a][e] = (e == c) ? b[a] : A[a][e];
    x[c] = static_cast<double>(det3(Mc) / D);
  }
  double sse = 0.0, mean = 0.0;
  for (size_t i = 0; i < u.size(); ++i)
  {
    const double r = u[i] - (x[0] * rows[i][0] + x[1] * rows[i][1] + x[2]);
    sse += r * r;
    mean += u[i];
  }
  mean /= u.size();
  double var = 0.0;
  for (double v : u)
    var += (v - mean) * (v - mean);
  var /= u.size();
  const auto res = itk::spinereg::ComputeLC2FromMoments(m, 0.0);
  EXPECT_NEAR(res.Alpha, x[0], 1e-8);
  EXPECT_NEAR(res.Beta, x[1], 1e-6);
  EXPECT_NEAR(res.Gamma, x[2], 1e-5);
  EXPECT_NEAR(res.LC2, 1.0 - sse / (u.size() * var), 1e-9);
  EXPECT_LT(res.LC2, 0.99);
  EXPECT_GT(res.LC2, 0.5);
}

TEST(LC2, SingularSystemsAreGuarded)
{
  // p constant on the fit voxels: alpha is not identifiable; no NaN, LC2 still exact.
  itk::spinereg::LC2Moments m;
  for (int i = 0; i < 100; ++i)
  {
    const double r = (i % 10) / 10.0;
    m.AddFit(-1429.0, r, 5.0 * r + 2.0);
  }
  auto res = itk::spinereg::ComputeLC2FromMoments(m, 0.0);
  ASSERT_TRUE(res.Valid);
  EXPECT_EQ(res.Rank, 2);
  EXPECT_NEAR(res.LC2, 1.0, 1e-9);
  EXPECT_TRUE(std::isfinite(res.Alpha) && std::isfinite(res.Beta) && std::isfinite(res.Gamma));
  // Everything constant: Var U = 0 -> invalid, LC2 = 0, no NaN.
  itk::spinereg::LC2Moments c;
  for (int i = 0; i < 10; ++i)
    c.AddFit(1.0, 2.0, 3.0);
  res = itk::spinereg::ComputeLC2FromMoments(c, 3.0);
  EXPECT_FALSE(res.Valid);
  EXPECT_EQ(res.LC2, 0.0);
  // Nothing at all.
  res = itk::spinereg::ComputeLC2FromMoments(itk::spinereg::LC2Moments(), 1.0);
  EXPECT_FALSE(res.Valid);
}

namespace
{
/** U = a p + b R + g (normal), psi (occluded), uMax (bone) built from the simulation itself. */
UltrasoundImageType::Pointer
ExactUltrasound(const CTImageType *                  ct,
                const UltrasoundImageType *          grid,
                const itk::Transform<double, 3, 3> * t,
                const VectorType &                   beam,
                double                               a,
                double                               b,
                double                               g,
                double                               psi,
                double                               boneValue)
{
  auto f = itk::UltrasoundSimulationFilter::New();
  f->SetInput(ct);
  f->SetReferenceImage(grid);
  f->SetTransform(t);
  f->SetBeamDirection(beam);
  f->Update();
  auto us = MakeImage<UltrasoundImageType>(1, 1, 1, 1.0, 0.0f);
  us->SetRegions(grid->GetLargestPossibleRegion());
  us->CopyInformation(grid);
  us->Allocate();
  const auto n = grid->GetLargestPossibleRegion().GetNumberOfPixels();
  for (size_t v = 0; v < n; ++v)
  {
    const auto   c = f->GetLabelOutput()->GetBufferPointer()[v];
    const double p = f->GetMappedCTOutput()->GetBufferPointer()[v], r = f->GetReflectionOutput()->GetBufferPointer()[v];
    double       u = a * p + b * r + g;
    if (c == itk::spinereg::UltrasoundOccluded)
      u = psi;
    else if (c == itk::spinereg::UltrasoundBoneInterface)
      u = boneValue;
    us->GetBufferPointer()[v] = static_cast<float>(u);
  }
  return us;
}

itk::LC2Metric::Pointer
MakeMetric(const CTImageType *             ct,
           const UltrasoundImageType *     us,
           itk::Euler3DTransform<double> * t,
           const VectorType &              beam)
{
  auto m = itk::LC2Metric::New();
  m->SetFixedImage(us);
  m->SetMovingImage(ct);
  m->SetMovingTransform(t);
  m->SetBeamDirection(beam);
  m->Initialize();
  return m;
}
} // namespace

TEST(LC2Metric, OneForTheExactSimulationInvariantToScaleAndOffsetDropsWithMisalignment)
{
  auto      scene = MakeSpineScene();
  auto      grid = MakeImage<UltrasoundImageType>(60, 70, 50, 1.0, 0.0f);
  PointType o;
  o[0] = 15;
  o[1] = 15;
  o[2] = 5;
  grid->SetOrigin(o);
  auto             t = itk::Euler3DTransform<double>::New();
  const VectorType beam = Vec(0, 0, 1);
  auto             us = ExactUltrasound(scene.CT, grid, t, beam, 0.04, 90.0, 110.0, 12.0, 400.0);
  auto             m = MakeMetric(scene.CT, us, t, beam);
  EXPECT_NEAR(m->GetValue(), -1.0, 1e-5);
  EXPECT_NEAR(m->GetLastResult().Alpha, 0.04, 1e-4);
  EXPECT_NEAR(m->GetLastResult().Beta, 90.0, 1e-2);
  EXPECT_NEAR(m->GetLastResult().Psi, 12.0, 1e-4);
  const double aligned = m->GetValue();

  // Scale and offset of U do not matter.
  auto us2 =
    ExactUltrasound(scene.CT, grid, t, beam, 0.04 * 3, 90.0 * 3, 110.0 * 3 - 50, 12.0 * 3 - 50, 400.0 * 3 - 50);
  auto m2 = MakeMetric(scene.CT, us2, t, beam);
  EXPECT_NEAR(m2->GetValue(), aligned, 1e-5);

  // Misalignment: LC2 falls, more with more motion.
  auto   t1 = itk::Euler3DTransform<double>::New();
  double previous = aligned;
  for (double mm : { 1.0, 3.0, 6.0 })
  {
    t1->SetTranslation(Vec(mm, 0.0, 0.5 * mm));
    auto         m3 = MakeMetric(scene.CT, us, t1, beam);
    const double v = m3->GetValue();
    EXPECT_GT(v, previous + 1e-3) << mm;
    previous = v;
  }
  t1->SetTranslation(Vec(0, 0, 0));
  t1->SetRotation(0.0, 0.1, 0.0);
  auto m4 = MakeMetric(scene.CT, us, t1, beam);
  EXPECT_GT(m4->GetValue(), aligned + 0.02);
}

TEST(LC2Metric, CoarseGridPatchWiseMaskAndClone)
{
  auto      scene = MakeSpineScene();
  auto      grid = MakeImage<UltrasoundImageType>(60, 70, 50, 1.0, 0.0f);
  PointType o;
  o[0] = 15;
  o[1] = 15;
  o[2] = 5;
  grid->SetOrigin(o);
  auto             t = itk::Euler3DTransform<double>::New();
  const VectorType beam = Vec(0, 0, 1);
  auto             us = ExactUltrasound(scene.CT, grid, t, beam, 0.04, 90.0, 110.0, 12.0, 400.0);
  auto             m = itk::LC2Metric::New();
  m->SetFixedImage(us);
  m->SetMovingImage(scene.CT);
  m->SetMovingTransform(t);
  m->SetBeamDirection(beam);
  m->SetUsePatchLC2(true);
  m->SetPatchRadius(2);
  m->Initialize();
  const double patchAligned = m->GetValue();
  EXPECT_LT(patchAligned, -0.9);
  auto t1 = itk::Euler3DTransform<double>::New();
  t1->SetTranslation(Vec(3, 0, 1.5));
  m->SetMovingTransform(t1);
  EXPECT_GT(m->GetValue(), patchAligned + 0.05);

  // Coarse grid: still best at the true pose.
  auto mc = itk::LC2Metric::New();
  mc->SetFixedImage(us);
  mc->SetMovingImage(scene.CT);
  mc->SetMovingTransform(t);
  mc->SetBeamDirection(beam);
  mc->SetEvaluationShrinkFactor(2);
  mc->Initialize();
  const double coarseAligned = mc->GetValue();
  mc->SetMovingTransform(t1);
  EXPECT_GT(mc->GetValue(), coarseAligned + 0.01);
  EXPECT_EQ(mc->GetEvaluationUltrasound()->GetLargestPossibleRegion().GetSize()[0], 30u);

  // A mask restricts the voxels: half the volume.
  auto mask = MakeImage<itk::spinereg::UltrasoundMaskImageType>(60, 70, 50, 1.0, 0);
  mask->SetOrigin(o);
  for (itk::ImageRegionIteratorWithIndex<itk::spinereg::UltrasoundMaskImageType> it(mask, mask->GetBufferedRegion());
       !it.IsAtEnd();
       ++it)
  {
    it.Set(it.GetIndex()[0] < 30 ? 1 : 0);
  }
  auto mm = itk::LC2Metric::New();
  mm->SetFixedImage(us);
  mm->SetMovingImage(scene.CT);
  mm->SetMovingTransform(t);
  mm->SetBeamDirection(beam);
  mm->SetFixedImageMask(mask);
  mm->Initialize();
  EXPECT_NEAR(mm->GetValue(), -1.0, 1e-5);
  EXPECT_NEAR(mm->GetLastResult().NumberOfVoxels, 30.0 * 70 * 50, 0.5);

  // Clones evaluate independently and identically.
  t->SetTranslation(Vec(1.0, -2.0, 0.5));
  const double            v0 = mm->GetValue();
  itk::LC2Metric::Pointer clone = mm->Clone();
  ASSERT_NE(clone, nullptr);
  EXPECT_EQ(clone->GetValue(), v0);
  EXPECT_NE(clone->GetMovingTransform(), mm->GetMovingTransform());

  {
    itk::LC2Metric::ParametersType p = clone->GetParameters();
    p[3] += 2.0;
    clone->SetParameters(p);
    EXPECT_NE(clone->GetValue(), v0);
    EXPECT_EQ(mm->GetValue(), v0);
  }
}

TEST(LC2Metric, DerivativePointsDownhill)
{
  auto      scene = MakeSpineScene();
  auto      grid = MakeImage<UltrasoundImageType>(60, 70, 50, 1.0, 0.0f);
  PointType o;
  o[0] = 15;
  o[1] = 15;
  o[2] = 5;
  grid->SetOrigin(o);
  auto             t0 = itk::Euler3DTransform<double>::New();
  const VectorType beam = Vec(0, 0, 1);
  auto             us = ExactUltrasound(scene.CT, grid, t0, beam, 0.04, 90.0, 110.0, 12.0, 400.0);
  auto             t = itk::Euler3DTransform<double>::New();
  t->SetTranslation(Vec(2.0, 0.0, 0.0));
  auto m = MakeMetric(scene.CT, us, t, beam);
  m->SetFiniteDifferenceStep(0.5);
  itk::LC2Metric::DerivativeType d;
  double                         v;
  m->GetValueAndDerivative(v, d);
  ASSERT_EQ(d.size(), 6u);
  EXPECT_LT(d[3], 0.0); // moving back towards x = 0 improves
  // Half a millimetre along the derivative's x component lowers the value.
  itk::LC2Metric::DerivativeType step(6);
  step.Fill(0.0);
  step[3] = d[3];
  m->UpdateTransformParameters(step, 0.5 / std::abs(d[3]));
  EXPECT_NEAR(m->GetParameters()[3], 1.5, 1e-9);
  EXPECT_LT(m->GetValue(), v);
}

TEST(LC2Metric, BadInput)
{
  auto      scene = MakeSpineScene();
  auto      grid = MakeImage<UltrasoundImageType>(30, 30, 30, 1.0, 0.0f);
  PointType o;
  o[0] = 20;
  o[1] = 20;
  o[2] = 10;
  grid->SetOrigin(o);
  auto             t = itk::Euler3DTransform<double>::New();
  const VectorType beam = Vec(0, 0, 1);
  auto             us = ExactUltrasound(scene.CT, grid, t, beam, 0.04, 90.0, 110.0, 12.0, 400.0);
  // No overlap at the initial pose.
  auto far = itk::Euler3DTransform<double>::New();
  far->SetTranslation(Vec(500, 0, 0));
  EXPECT_THROW(MakeMetric(scene.CT, us, far, beam), itk::ExceptionObject);
  // Constant ultrasound.
  auto flat = MakeImage<UltrasoundImageType>(30, 30, 30, 1.0, 77.0f);
  flat->SetOrigin(o);
  EXPECT_THROW(MakeMetric(scene.CT, flat, t, beam), itk::ExceptionObject);
  // Zero beam direction.
  EXPECT_THROW(MakeMetric(scene.CT, us, t, Vec(0, 0, 0)), itk::ExceptionObject);
  // A CT without bone.
  auto soft = MakeImage<CTImageType>(60, 60, 60, 1.0, 40.0f);
  EXPECT_THROW(MakeMetric(soft, us, t, beam), itk::ExceptionObject);
  // NaN in the ultrasound.
  auto nan = ExactUltrasound(scene.CT, grid, t, beam, 0.04, 90.0, 110.0, 12.0, 400.0);
  nan->SetPixel({ { 3, 3, 3 } }, std::nanf(""));
  EXPECT_THROW(MakeMetric(scene.CT, nan, t, beam), itk::ExceptionObject);
  // During optimisation, leaving the CT gives NoOverlapValue rather than NaN or a throw.
  auto m = MakeMetric(scene.CT, us, t, beam);
  t->SetTranslation(Vec(800, 0, 0));
  EXPECT_EQ(m->GetValue(), m->GetNoOverlapValue());
  EXPECT_TRUE(m->GetLastEvaluationHadNoOverlap());
}

// --- Rigid registration ---------------------------------------------------------------

namespace
{
/** The History contract: one level start per level, evaluations non-decreasing
 * (cumulative), values non-increasing within a level, ending at MetricFinal. */
void
ExpectValidHistory(const itk::spinereg::UltrasoundRigidRegistrationResult & result, size_t levels)
{
  ASSERT_FALSE(result.History.empty());
  ASSERT_EQ(result.HistoryLevelStarts.size(), levels);
  EXPECT_EQ(result.HistoryLevelStarts[0], 0u);
  EXPECT_GT(result.History.size(), 2 * levels); // more than the level starts: one entry per generation
  for (size_t k = 1; k < result.History.size(); ++k)
  {
    EXPECT_GE(result.History[k].first, result.History[k - 1].first) << k;
    const bool levelStart = std::find(result.HistoryLevelStarts.begin(), result.HistoryLevelStarts.end(), k) !=
                            result.HistoryLevelStarts.end();
    if (!levelStart)
    {
      EXPECT_LE(result.History[k].second, result.History[k - 1].second) << k;
    }
  }
  EXPECT_EQ(result.History.back().first, result.Evaluations);
  EXPECT_DOUBLE_EQ(result.History.back().second, result.MetricFinal);
  // The first entry is the start pose on the coarse grid; the first level improves on it.
  const size_t firstLevelEnd = levels > 1 ? result.HistoryLevelStarts[1] - 1 : result.History.size() - 1;
  EXPECT_LT(result.History[firstLevelEnd].second, result.History[0].second);
}
} // namespace

namespace
{
/** The rigid registration tests' case: the spine scene, a true pose (ultrasound world -> CT) about c,
 * the independent ultrasound model's image at it, and TRE corners about c. */
struct RigidCase
{
  SpineScene                                 Scene;
  PointType                                  C;
  itk::spinereg::RigidTransformType::Pointer Truth;
  UltrasoundImageType::Pointer               US;
  itk::spinereg::PointListType               Corners;
};

RigidCase
MakeRigidCase()
{
  RigidCase r;
  r.Scene = MakeSpineScene();
  r.C[0] = 45;
  r.C[1] = 50;
  r.C[2] = 35;
  r.Truth = itk::spinereg::MakeRigidTransform(r.C, 0.03, -0.02, 0.05, 2.0, -1.0, 1.5);
  r.US = MakeUltrasoundLike(r.Scene.CT, r.Truth, 11);
  r.Corners = itk::spinereg::BoxCorners(r.C - Vec(20, 35, 15), r.C + Vec(20, 35, 15));
  return r;
}
} // namespace

TEST(UltrasoundRigidRegistration, RecoversThePoseFromTenMillimetresTenDegrees)
{
  const auto   k = MakeRigidCase();
  const auto & scene = k.Scene;
  const auto & c = k.C;
  const auto & truth = k.Truth;
  const auto & us = k.US;
  const auto & corners = k.Corners;
  // Start 10 mm / 10 degrees away (norms).
  const double deg = itk::Math::pi / 180.0;
  auto         offset = itk::spinereg::MakeRigidTransform(c, 6.0 * deg, -5.0 * deg, 6.0 * deg, 6.0, -5.0, 6.0);
  auto         init = itk::spinereg::ComposeRigid(truth, offset);
  itk::spinereg::UltrasoundRigidRegistrationOptions options;
  auto result = itk::spinereg::RegisterUltrasoundRigid(scene.CT, us, Vec(0, 0, 1), scene.Labels, init, options);
  ASSERT_TRUE(result.Transform);
  const double treInit = itk::spinereg::ComputeTargetRegistrationError(init, truth, corners);
  const double tre = itk::spinereg::ComputeTargetRegistrationError(result.Transform, truth, corners);
  std::cout << "initial TRE " << treInit << " mm, final TRE " << tre << " mm, metric " << result.MetricInitial << " -> "
            << result.MetricFinal << ", " << result.Evaluations << " evaluations, " << result.Seconds << " s, "
            << result.StopReason << std::endl;
  EXPECT_GT(treInit, 9.0);
  EXPECT_LT(tre, 3.0); // the protocol's success criterion
  EXPECT_LT(result.MetricFinal, result.MetricInitial);
  EXPECT_GT(result.Evaluations, 10u);
  // The first level's independent runs: their evaluations all count, the History spans them.
  EXPECT_GT(result.Evaluations, static_cast<itk::SizeValueType>(options.FirstLevelRuns) * 900u);
  ExpectValidHistory(result, options.ShrinkFactors.size());
  // On the right level the wrong-level check (on by default) keeps the registration's own result, unchanged,
  // and counts the evaluations of its two first-level searches.
  EXPECT_EQ(result.LevelShift, 0);
  EXPECT_NE(result.StopReason.find("level check"), std::string::npos);
  options.CheckNeighbouringLevels = false;
  const auto own = itk::spinereg::RegisterUltrasoundRigid(scene.CT, us, Vec(0, 0, 1), scene.Labels, init, options);
  EXPECT_EQ(own.Transform->GetParameters(), result.Transform->GetParameters());
  EXPECT_EQ(own.Transform->GetCenter(), result.Transform->GetCenter());
  EXPECT_EQ(own.MetricFinal, result.MetricFinal);
  EXPECT_GE(result.Evaluations, own.Evaluations + 2 * (options.NeighbouringLevelEvaluations - 30u));
}

TEST(UltrasoundRigidRegistration, TheLevelCheckRecoversAStartOneVertebraOff)
{
  // The scene's three vertebrae are 30 mm apart along y. A start one vertebra off (plus a few mm / deg)
  // puts the truth beyond the search range (+-25 mm of the start): the registration alone stays on the
  // wrong level, the level check finds the right one.
  const auto   k = MakeRigidCase();
  const auto & scene = k.Scene;
  const auto & truth = k.Truth;
  const auto & us = k.US;
  const auto & corners = k.Corners;
  const double deg = itk::Math::pi / 180.0;
  // p_ct = truth(p_us) + 30 mm along y: the ultrasound's vertebra k meets the CT's vertebra k + 1.
  auto offLevel = itk::spinereg::MakeRigidTransform(k.C, 2.0 * deg, -2.0 * deg, 2.0 * deg, 2.0, 30.0 - 2.0, 1.5);
  auto init = itk::spinereg::ComposeRigid(offLevel, truth);
  itk::spinereg::UltrasoundRigidRegistrationOptions options;
  options.CheckNeighbouringLevels = false;
  const auto alone = itk::spinereg::RegisterUltrasoundRigid(scene.CT, us, Vec(0, 0, 1), scene.Labels, init, options);
  options.CheckNeighbouringLevels = true;
  const auto checked = itk::spinereg::RegisterUltrasoundRigid(scene.CT, us, Vec(0, 0, 1), scene.Labels, init, options);
  const double treAlone = itk::spinereg::ComputeTargetRegistrationError(alone.Transform, truth, corners);
  const double treChecked = itk::spinereg::ComputeTargetRegistrationError(checked.Transform, truth, corners);
  std::cout << "one vertebra off: TRE " << treAlone << " mm alone (" << alone.MetricFinal << "), " << treChecked
            << " mm with the level check (" << checked.MetricFinal << "), " << checked.StopReason << std::endl;
  EXPECT_GT(treAlone, 15.0);
  EXPECT_EQ(alone.LevelShift, 0);
  EXPECT_LT(treChecked, 3.0);
  EXPECT_EQ(checked.LevelShift, -1); // toward the lower labels
  EXPECT_LT(checked.MetricFinal, alone.MetricFinal);
  ExpectValidHistory(checked, options.ShrinkFactors.size());
}

TEST(UltrasoundRigidRegistration, CMAESWithMetricClonesOnAThreadPool)
{
  // Plumbing of the CMA-ES path (bounds, scales, one metric clone per thread):
  // on an ultrasound made by the simulation itself the optimum is the truth.
  auto      scene = MakeSpineScene();
  auto      grid = MakeImage<UltrasoundImageType>(60, 70, 50, 1.0, 0.0f);
  PointType o;
  o[0] = 15;
  o[1] = 15;
  o[2] = 5;
  grid->SetOrigin(o);
  auto      identity = itk::Euler3DTransform<double>::New();
  auto      us = ExactUltrasound(scene.CT, grid, identity, Vec(0, 0, 1), 0.04, 90.0, 110.0, 12.0, 400.0);
  PointType c;
  c[0] = 45;
  c[1] = 50;
  c[2] = 30;
  const double deg = itk::Math::pi / 180.0;
  auto         init = itk::spinereg::MakeRigidTransform(c, 2.0 * deg, -2.0 * deg, 1.5 * deg, 2.0, -1.5, 1.5);
  itk::spinereg::UltrasoundRigidRegistrationOptions options;
  options.Optimizer = itk::spinereg::UltrasoundRigidRegistrationOptions::OptimizerType::CMAES;
  options.ShrinkFactors = { 2 };
  options.EvaluationsPerLevel = { 400 };
  options.InitialTranslationRadius = 2.0;
  options.InitialRotationRadius = 0.03;
  options.PopulationPerLevel = { 0 }; // a local search from close by: the default population
  options.FirstLevelRuns = 1;
  options.CheckNeighbouringLevels = false; // one search's budget, asserted below
  options.MaximumNumberOfThreads = 2;
  // The ultrasound is the simulation's own image: the simulation's LC2 has its optimum at the truth.
  options.MeasurePerLevel = { itk::spinereg::UltrasoundRigidRegistrationOptions::MeasureType::Simulation };
  auto         result = itk::spinereg::RegisterUltrasoundRigid(scene.CT, us, Vec(0, 0, 1), scene.Labels, init, options);
  const auto   corners = itk::spinereg::BoxCorners(c - Vec(20, 30, 15), c + Vec(20, 30, 15));
  const double tre = itk::spinereg::ComputeTargetRegistrationError(result.Transform, identity, corners);
  std::cout << "CMA-ES: TRE " << tre << " mm, " << result.Evaluations << " evaluations, " << result.StopReason
            << std::endl;
  EXPECT_LT(tre, 1.0);
  EXPECT_LT(result.MetricFinal, result.MetricInitial);
  EXPECT_LE(result.Evaluations, 400u + 20u);
  ExpectValidHistory(result, 1);
  // The (1+1)-ES path records its iterations the same way.
  options.Optimizer = itk::spinereg::UltrasoundRigidRegistrationOptions::OptimizerType::OnePlusOne;
  options.IterationsPerLevel = { 60 };
  const auto es = itk::spinereg::RegisterUltrasoundRigid(scene.CT, us, Vec(0, 0, 1), scene.Labels, init, options);
  ExpectValidHistory(es, 1);
}

TEST(UltrasoundSimulation, AirOutsideTheMaskMakesNoInterface)
{
  // Air above the skin (k < 5), soft tissue, bone from k = 20. With the air
  // outside the field of view, the skin is no interface and the bone is found.
  auto ct = MakeSlab(12, 40, 20, 1000.0f);
  for (itk::ImageRegionIteratorWithIndex<CTImageType> it(ct, ct->GetBufferedRegion()); !it.IsAtEnd(); ++it)
  {
    if (it.GetIndex()[2] < 5)
    {
      it.Set(-1000.0f);
    }
  }
  itk::spinereg::UltrasoundSimulationKernel kernel;
  kernel.SetCT(ct);
  kernel.SetGridFromImage(ct);
  kernel.SetProbe(itk::spinereg::UltrasoundProbeGeometry::MakeLinear(Vec(0, 0, 1)));
  std::vector<unsigned char> mask(12 * 12 * 40, 1);
  for (size_t v = 0; v < mask.size(); ++v)
  {
    mask[v] = (v / (12 * 12)) >= 5 ? 1 : 0;
  }
  auto                       identity = itk::Euler3DTransform<double>::New();
  std::vector<unsigned char> label(mask.size());
  kernel.SetMask(&mask);
  kernel.Prepare();
  kernel.Run(identity, nullptr, nullptr, label.data());
  auto at = [&](long k) { return static_cast<unsigned>(label[6 + 12 * (6 + 12 * k)]); };
  EXPECT_EQ(at(2), itk::spinereg::UltrasoundOutside);
  EXPECT_EQ(at(5), itk::spinereg::UltrasoundNormal);
  EXPECT_EQ(at(12), itk::spinereg::UltrasoundNormal);
  EXPECT_EQ(at(19), itk::spinereg::UltrasoundNormal);
  EXPECT_EQ(at(20), itk::spinereg::UltrasoundBoneInterface);
  EXPECT_EQ(at(25), itk::spinereg::UltrasoundOccluded);
  // Without the mask the air-skin step (1000 HU) is itself a full reflector.
  kernel.SetMask(nullptr);
  kernel.Prepare();
  kernel.Run(identity, nullptr, nullptr, label.data());
  EXPECT_EQ(at(4), itk::spinereg::UltrasoundBoneInterface);
  EXPECT_EQ(at(12), itk::spinereg::UltrasoundOccluded);
}

TEST(UltrasoundSimulation, RunOnSampledCTEqualsRunThroughTheTransform)
{
  // The seam for callers that sample the CT themselves (groupwise compositing):
  // feeding the kernel the CT resampled on the grid by hand must give the same
  // reflection, labels and LC2 moments as resampling through the transform.
  auto scene = MakeSpineScene();
  auto us = MakeImage<UltrasoundImageType>(40, 44, 36, 1.2, 0.0f);
  auto t = itk::Euler3DTransform<double>::New();
  t->SetRotation(0.05, -0.04, 0.1);
  t->SetTranslation(Vec(3, -2, 1));
  itk::spinereg::UltrasoundSimulationKernel kernel;
  kernel.SetCT(scene.CT);
  kernel.SetGridFromImage(us);
  kernel.SetProbe(itk::spinereg::UltrasoundProbeGeometry::MakeLinear(Vec(0.1, 0.2, 1.0)));
  kernel.Prepare();
  const auto         n = kernel.GetNumberOfVoxels();
  std::vector<float> uval(n);
  for (size_t v = 0; v < n; ++v)
  {
    uval[v] = static_cast<float>((v * 7919) % 255);
  }
  std::vector<float>         r1(n), r2(n), p1(n), p2(n);
  std::vector<unsigned char> l1(n), l2(n);
  itk::spinereg::LC2Moments  m1, m2;
  kernel.Run(t, r1.data(), p1.data(), l1.data(), uval.data(), &m1);

  // Sample by hand: trilinear through the transform, with ITK's interpolator.
  auto interpolator = itk::LinearInterpolateImageFunction<CTImageType, double>::New();
  interpolator->SetInputImage(scene.CT);
  std::vector<float>         hu(n, 0.0f);
  std::vector<unsigned char> ov(n, 0);
  const auto                 size = us->GetLargestPossibleRegion().GetSize();
  size_t                     sampled = 0;
  for (size_t row = 0; row < size[1] * size[2]; ++row)
  {
    int lo, hi;
    kernel.GetRowRange(row, lo, hi);
    for (int i0 = lo; i0 < hi; ++i0)
    {
      UltrasoundImageType::IndexType idx = {
        { i0, static_cast<long>(row % size[1]), static_cast<long>(row / size[1]) }
      };
      UltrasoundImageType::PointType x;
      us->TransformIndexToPhysicalPoint(idx, x);
      const auto   y = t->TransformPoint(x);
      const size_t v = row * size[0] + i0;
      if (interpolator->IsInsideBuffer(y))
      {
        hu[v] = static_cast<float>(interpolator->Evaluate(y));
        ov[v] = 1;
      }
      ++sampled;
    }
  }
  ASSERT_GT(sampled, n / 2);
  // Overwrite the kernel's own resampled CT, so only the given buffers can reproduce r1.
  kernel.Run(itk::Euler3DTransform<double>::New(), nullptr, nullptr, nullptr);
  kernel.RunOnSampledCT(hu.data(), ov.data(), r2.data(), p2.data(), l2.data(), uval.data(), &m2);
  size_t labelDiffs = 0;
  double maxR = 0.0;
  for (size_t v = 0; v < n; ++v)
  {
    labelDiffs += l1[v] != l2[v] ? 1 : 0;
    maxR = std::max(maxR, std::abs(double(r1[v]) - r2[v]));
  }
  // Edge voxels may differ in the overlap test (ITK's inside-buffer vs the
  // kernel's edge clamp) and the float vs double sampling; nothing else.
  EXPECT_LT(labelDiffs, n / 200);
  EXPECT_LT(maxR, 0.05);
  EXPECT_NEAR(m1.GetTotalCount(), m2.GetTotalCount(), 0.01 * m1.GetTotalCount());
  EXPECT_THROW(kernel.RunOnSampledCT(nullptr, ov.data(), r2.data(), nullptr, nullptr), itk::ExceptionObject);
  int lo, hi;
  EXPECT_THROW(kernel.GetRowRange(n, lo, hi), itk::ExceptionObject);
}

TEST(UltrasoundSimulation, SIMDPathsEqualTheScalarCode)
{
  // The AVX2 resampling and march (blocks of 8 interior voxels, masked tails)
  // must give the scalar code's reflection, mapped CT and labels bit for bit,
  // and its LC2 moments up to the order of the sums. Beams along grid axes 2
  // and 1 and oblique ones swept along them (marched in AVX2, the oblique ones
  // with a bilinear upstream sample), and beams swept along axis 0 (scalar
  // march); a mask with holes and ragged row ends, and a grid that reaches
  // past the CT (edge clamping, no overlap).
  auto scene = MakeSpineScene();
  auto us = MakeImage<UltrasoundImageType>(61, 53, 47, 1.1, 0.0f);
  auto t = itk::Euler3DTransform<double>::New();
  t->SetRotation(0.08, -0.06, 0.12);
  t->SetTranslation(Vec(4, -3, 2));
  const auto                 size = us->GetLargestPossibleRegion().GetSize();
  const size_t               n = size[0] * size[1] * size[2];
  std::vector<unsigned char> mask(n, 0);
  std::vector<float>         uval(n);
  for (size_t k = 0; k < size[2]; ++k)
  {
    for (size_t j = 0; j < size[1]; ++j)
    {
      for (size_t i = 0; i < size[0]; ++i)
      {
        const size_t v = i + size[0] * (j + size[1] * k);
        // A slanted, ragged field of view with a hole.
        const double lo = 3.0 + 0.2 * j + 3.0 * std::sin(0.7 * k), hi = 57.0 - 0.1 * k;
        const bool   hole = std::abs(double(i) - 30.0) < 4.0 && std::abs(double(k) - 20.0) < 5.0;
        mask[v] = (i >= lo && i <= hi && !hole) ? 1 : 0;
        uval[v] = static_cast<float>((v * 7919) % 251);
      }
    }
  }
  const bool simd = itk::spinereg::UltrasoundSimulationKernel::SIMDAvailable();
  if (!simd)
  {
    std::cout << "no AVX2 on this CPU: both runs take the scalar code" << std::endl;
  }
  for (const auto & beam :
       { Vec(0, 0, 1), Vec(0, -1, 0), Vec(0.2, 0.1, 1.0), Vec(-0.04, -1.0, 0.01), Vec(1, 0, 0), Vec(-1, 0.1, 0) })
  {
    for (const bool withMask : { true, false })
    {
      std::vector<float>         r[2], p[2];
      std::vector<unsigned char> l[2];
      itk::spinereg::LC2Moments  m[2];
      for (int pass = 0; pass < 2; ++pass)
      {
        itk::spinereg::UltrasoundSimulationKernel kernel;
        kernel.SetCT(scene.CT);
        kernel.SetGridFromImage(us);
        kernel.SetProbe(itk::spinereg::UltrasoundProbeGeometry::MakeLinear(beam));
        kernel.SetMask(withMask ? &mask : nullptr);
        kernel.SetUseSIMD(pass == 1);
        kernel.Prepare();
        r[pass].assign(n, -1.0f);
        p[pass].assign(n, -1.0f);
        l[pass].assign(n, 255);
        kernel.Run(t, r[pass].data(), p[pass].data(), l[pass].data(), uval.data(), &m[pass]);
        // The moments alone (no outputs) take the other instantiation of the march.
        itk::spinereg::LC2Moments alone;
        kernel.Run(t, nullptr, nullptr, nullptr, uval.data(), &alone);
        EXPECT_EQ(alone.N, m[pass].N);
        EXPECT_NEAR(alone.SUp, m[pass].SUp, 1e-12 * std::abs(m[pass].SUp));
      }
      const std::string what = "beam " + std::to_string(beam[0]) + "," + std::to_string(beam[1]) + "," +
                               std::to_string(beam[2]) + (withMask ? " masked" : "");
      size_t bone = 0, occluded = 0, normal = 0, outside = 0;
      for (size_t v = 0; v < n; ++v)
      {
        ASSERT_EQ(l[0][v], l[1][v]) << what << " voxel " << v;
        ASSERT_EQ(r[0][v], r[1][v]) << what << " voxel " << v;
        ASSERT_EQ(p[0][v], p[1][v]) << what << " voxel " << v;
        bone += l[0][v] == itk::spinereg::UltrasoundBoneInterface;
        occluded += l[0][v] == itk::spinereg::UltrasoundOccluded;
        normal += l[0][v] == itk::spinereg::UltrasoundNormal;
        outside += l[0][v] == itk::spinereg::UltrasoundOutside;
      }
      // Every class occurs (the comparison covers them all).
      EXPECT_GT(bone, 100u) << what;
      EXPECT_GT(occluded, 1000u) << what;
      EXPECT_GT(normal, 1000u) << what;
      EXPECT_GT(outside, 100u) << what;
      // Counts are exact; sums agree up to their order.
      EXPECT_EQ(m[0].N, m[1].N) << what;
      EXPECT_EQ(m[0].OccN, m[1].OccN) << what;
      EXPECT_EQ(m[0].BoneN, m[1].BoneN) << what;
      const double a[] = { m[0].Sp,  m[0].SR,  m[0].Spp,   m[0].SpR,    m[0].SRR,    m[0].SU,     m[0].SUp,
                           m[0].SUR, m[0].SUU, m[0].OccSU, m[0].OccSUU, m[0].BoneSU, m[0].BoneSUU };
      const double b[] = { m[1].Sp,  m[1].SR,  m[1].Spp,   m[1].SpR,    m[1].SRR,    m[1].SU,     m[1].SUp,
                           m[1].SUR, m[1].SUU, m[1].OccSU, m[1].OccSUU, m[1].BoneSU, m[1].BoneSUU };
      for (int k = 0; k < 13; ++k)
      {
        EXPECT_NEAR(a[k], b[k], 1e-11 * std::max(1.0, std::abs(a[k]))) << what << " sum " << k;
      }
    }
  }
}

TEST(LC2Metric, FittedBoneValueIsExactWhereMaxUIsNot)
{
  // Bone-interface voxels at 90 while max U is the bright tissue elsewhere: with
  // f = max U (Gill 2009) LC2 < 1; with the bone value fitted (its mean U) the
  // exact simulation gives LC2 = 1 again.
  auto      scene = MakeSpineScene();
  auto      grid = MakeImage<UltrasoundImageType>(60, 70, 50, 1.0, 0.0f);
  PointType o;
  o[0] = 15;
  o[1] = 15;
  o[2] = 5;
  grid->SetOrigin(o);
  auto identity = itk::Euler3DTransform<double>::New();
  auto us = ExactUltrasound(scene.CT, grid, identity, Vec(0, 0, 1), 0.05, 120.0, 140.0, 12.0, 90.0);
  auto m = MakeMetric(scene.CT, us, identity, Vec(0, 0, 1));
  ASSERT_GT(m->GetUltrasoundMaximum(), 95.0);
  const double withMax = -m->GetValue();
  m->SetFitBoneInterfaceValue(true);
  const double fitted = -m->GetValue();
  EXPECT_LT(withMax, 0.99);
  EXPECT_NEAR(fitted, 1.0, 1e-6);
  // Misalignment still costs with the fitted value.
  auto p = identity->GetParameters();
  p[4] += 3.0;
  identity->SetParameters(p);
  EXPECT_LT(-m->GetValue(), fitted - 0.05);
  // Clones keep the setting.
  itk::LC2Metric::Pointer c = m->Clone();
  EXPECT_TRUE(c->GetFitBoneInterfaceValue());
}

TEST(UltrasoundRigidRegistration, FieldOfViewMaskCentroidAndCrop)
{
  // Field of view = the non-zero voxels; the centroid is that of the mask in the world
  // (direction and origin honoured); the CT crop samples like the CT it came from.
  auto                               us = MakeImage<UltrasoundImageType>(20, 10, 8, 2.0, 0.0f);
  UltrasoundImageType::DirectionType D;
  D.Fill(0.0);
  D(0, 1) = 1.0;
  D(1, 0) = -1.0;
  D(2, 2) = 1.0;
  us->SetDirection(D);
  PointType o;
  o[0] = 10;
  o[1] = 60;
  o[2] = 5;
  us->SetOrigin(o);
  for (long k = 0; k < 8; ++k)
    for (long j = 0; j < 10; ++j)
      for (long i = 5; i < 15; ++i)
        us->SetPixel({ { i, j, k } }, 1.0f + i);
  auto   mask = itk::spinereg::MakeUltrasoundFieldOfViewMask(us);
  size_t inside = 0;
  for (size_t v = 0; v < 20 * 10 * 8; ++v)
    inside += mask->GetBufferPointer()[v];
  EXPECT_EQ(inside, 10u * 10u * 8u);
  EXPECT_EQ(mask->GetDirection(), D);
  const auto                      c = itk::spinereg::ComputeFieldOfViewCentroid(us, mask);
  PointType                       expected;
  itk::ContinuousIndex<double, 3> mid;
  mid[0] = 9.5; // i = 5..14
  mid[1] = 4.5;
  mid[2] = 3.5;
  us->TransformContinuousIndexToPhysicalPoint(mid, expected);
  for (unsigned d = 0; d < 3; ++d)
    EXPECT_NEAR(c[d], expected[d], 1e-9);
  auto blank = MakeImage<UltrasoundImageType>(4, 4, 4, 1.0, 0.0f);
  EXPECT_THROW(itk::spinereg::MakeUltrasoundFieldOfViewMask(blank), itk::ExceptionObject);

  auto       scene = MakeSpineScene();
  auto       t = itk::spinereg::MakeRigidTransform(c, 0.05, -0.03, 0.02, 20.0, -20.0, 25.0);
  auto       crop = itk::spinereg::CropCTToUltrasound(scene.CT, us, mask, t, 5.0);
  const auto full = scene.CT->GetLargestPossibleRegion().GetSize();
  const auto part = crop->GetLargestPossibleRegion().GetSize();
  EXPECT_LT(part[0] * part[1] * part[2], full[0] * full[1] * full[2]);
  // Same HU at the same physical points.
  for (long i = 0; i < static_cast<long>(part[0]); i += 3)
  {
    PointType p;
    crop->TransformIndexToPhysicalPoint({ { i, long(part[1] / 2), long(part[2] / 2) } }, p);
    const auto idx = scene.CT->TransformPhysicalPointToIndex(p);
    EXPECT_EQ(crop->GetPixel({ { i, long(part[1] / 2), long(part[2] / 2) } }), scene.CT->GetPixel(idx));
  }
  // The field of view's corners through the transform lie in the crop.
  PointType corner;
  us->TransformIndexToPhysicalPoint({ { 5, 0, 0 } }, corner);
  const auto q = t->TransformPoint(corner);
  EXPECT_TRUE(
    crop->GetLargestPossibleRegion().IsInside(crop->TransformPhysicalPointToContinuousIndex<double, double>(q)) ||
    !scene.CT->GetLargestPossibleRegion().IsInside(
      scene.CT->TransformPhysicalPointToContinuousIndex<double, double>(q)));
}

TEST(UltrasoundRigidRegistration, ShrinkCTByAveragingKeepsGeometry)
{
  // A CT linear in physical space (oblique direction, anisotropic spacing): the
  // mean of a linear function over a full block is its value at the block's
  // centre, so every full output voxel equals the function at its own centre.
  auto                     ct = MakeImage<CTImageType>(13, 10, 7, 1.0, 0.0f);
  CTImageType::SpacingType sp;
  sp[0] = 0.7;
  sp[1] = 0.9;
  sp[2] = 1.3;
  ct->SetSpacing(sp);
  PointType o;
  o[0] = -4.0;
  o[1] = 7.5;
  o[2] = 2.0;
  ct->SetOrigin(o);
  auto rot = itk::Euler3DTransform<double>::New();
  rot->SetRotation(0.3, -0.2, 0.5);
  ct->SetDirection(rot->GetMatrix());
  auto f = [](const PointType & p) { return 3.0 * p[0] - 2.0 * p[1] + 0.5 * p[2] + 10.0; };
  for (itk::ImageRegionIteratorWithIndex<CTImageType> it(ct, ct->GetLargestPossibleRegion()); !it.IsAtEnd(); ++it)
  {
    PointType p;
    ct->TransformIndexToPhysicalPoint(it.GetIndex(), p);
    it.Set(static_cast<float>(f(p)));
  }
  const std::array<unsigned, 3> factors{ { 3, 2, 1 } };
  auto                          small = itk::spinereg::ShrinkCTByAveraging(ct, factors);
  const auto                    size = small->GetLargestPossibleRegion().GetSize();
  EXPECT_EQ(size[0], 5u); // ceil(13 / 3)
  EXPECT_EQ(size[1], 5u);
  EXPECT_EQ(size[2], 7u);
  EXPECT_NEAR(small->GetSpacing()[0], 2.1, 1e-12);
  EXPECT_NEAR(small->GetSpacing()[1], 1.8, 1e-12);
  EXPECT_NEAR(small->GetSpacing()[2], 1.3, 1e-12);
  EXPECT_EQ(small->GetDirection(), ct->GetDirection());
  for (long k = 0; k < 7; ++k)
  {
    for (long j = 0; j < 5; ++j)
    {
      for (long i = 0; i < 4; ++i) // i = 4 is a partial block (voxel 12 only)
      {
        PointType p;
        small->TransformIndexToPhysicalPoint({ { i, j, k } }, p);
        EXPECT_NEAR(small->GetPixel({ { i, j, k } }), f(p), 1e-3) << i << " " << j << " " << k;
      }
      // The partial block averages what is there: input voxel (12, 2j..2j+1, k).
      const double partial = 0.5 * (ct->GetPixel({ { 12, 2 * j, k } }) + ct->GetPixel({ { 12, 2 * j + 1, k } }));
      EXPECT_NEAR(small->GetPixel({ { 4, j, k } }), partial, 1e-3);
    }
  }
  // Factors of 1: a copy.
  auto copy = itk::spinereg::ShrinkCTByAveraging(ct, { { 1, 1, 1 } });
  EXPECT_EQ(copy->GetOrigin(), ct->GetOrigin());
  EXPECT_EQ(copy->GetPixel({ { 5, 6, 3 } }), ct->GetPixel({ { 5, 6, 3 } }));
  EXPECT_THROW(itk::spinereg::ShrinkCTByAveraging(ct, { { 0, 1, 1 } }), itk::ExceptionObject);
  EXPECT_THROW(itk::spinereg::ShrinkCTByAveraging(nullptr, { { 1, 1, 1 } }), itk::ExceptionObject);
}

namespace
{
/** A reference for IntensityGradientPatchLC2: every lattice patch fitted on
 * its own by a dense least-squares solve (no running sums), as the class
 * documents it. */
double
BruteForceIntensityGradientPatchLC2(const std::vector<float> &         hu,
                                    const std::vector<float> &         u,
                                    const std::vector<unsigned char> & mask,
                                    const long                         n[3],
                                    const double                       spacing[3],
                                    const double                       beam[3],
                                    bool                               withBeam,
                                    long                               r,
                                    long                               s)
{
  const long st[3] = { 1, n[0], n[0] * n[1] };
  auto       features = [&](long v, const long i[3]) {
    double g[3];
    for (unsigned d = 0; d < 3; ++d)
    {
      const long   dn = i[d] > 0 ? st[d] : 0, up = i[d] + 1 < n[d] ? st[d] : 0;
      const double h = (dn && up) ? 0.5 : 1.0;
      g[d] = h * (double(hu[v + up]) - double(hu[v - dn])) / spacing[d];
    }
    std::vector<double> f{ hu[v], std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]) };
    if (withBeam)
    {
      f.push_back(std::max(0.0, beam[0] * g[0] + beam[1] * g[1] + beam[2] * g[2]));
    }
    return f;
  };
  double       acc = 0.0, wsum = 0.0;
  const double window = std::pow(2.0 * r + 1.0, 3);
  for (long c2 = 0; c2 < n[2]; c2 += s)
    for (long c1 = 0; c1 < n[1]; c1 += s)
      for (long c0 = 0; c0 < n[0]; c0 += s)
      {
        std::vector<std::vector<double>> rows;
        std::vector<double>              us;
        for (long k = std::max(0L, c2 - r); k <= std::min(n[2] - 1, c2 + r); ++k)
          for (long j = std::max(0L, c1 - r); j <= std::min(n[1] - 1, c1 + r); ++j)
            for (long i = std::max(0L, c0 - r); i <= std::min(n[0] - 1, c0 + r); ++i)
            {
              const long v = i + n[0] * (j + n[1] * k);
              if (mask[v])
              {
                const long idx[3] = { i, j, k };
                rows.push_back(features(v, idx));
                us.push_back(u[v]);
              }
            }
        if (rows.size() < 0.5 * window)
        {
          continue;
        }
        const size_t    m = rows.size(), p = rows[0].size() + 1;
        Eigen::MatrixXd X(m, p);
        Eigen::VectorXd y(m);
        for (size_t a = 0; a < m; ++a)
        {
          for (size_t b = 0; b + 1 < p; ++b)
          {
            X(a, b) = rows[a][b];
          }
          X(a, p - 1) = 1.0;
          y(a) = us[a];
        }
        const double sst = (y.array() - y.mean()).square().sum();
        if (!(sst > 0.0))
        {
          continue;
        }
        const Eigen::VectorXd beta = X.completeOrthogonalDecomposition().solve(y);
        const double          lc2 = 1.0 - (y - X * beta).squaredNorm() / sst;
        const double          w = std::sqrt(sst / m);
        acc += w * lc2;
        wsum += w;
      }
  return acc / wsum;
}
} // namespace

TEST(IntensityGradientPatchLC2, EqualsAPatchByPatchLeastSquaresFitForAnyThreadCount)
{
  const long                      n[3] = { 23, 19, 17 };
  const double                    spacing[3] = { 1.5, 1.0, 2.0 };
  const double                    G[9] = { 1 / 1.5, 0, 0, 0, 1.0, 0, 0, 0, 0.5 };
  const double                    beam[3] = { 0.0, 0.6, 0.8 };
  const size_t                    nv = static_cast<size_t>(n[0] * n[1] * n[2]);
  std::vector<float>              hu(nv), u(nv);
  std::vector<unsigned char>      mask(nv, 0);
  std::mt19937                    rng(7);
  std::normal_distribution<float> g(0.0f, 1.0f);
  for (long k = 0; k < n[2]; ++k)
    for (long j = 0; j < n[1]; ++j)
      for (long i = 0; i < n[0]; ++i)
      {
        const size_t v = static_cast<size_t>(i + n[0] * (j + n[1] * k));
        // Smooth structure (an oblique "bone" slab) plus noise; U unrelated noise plus a trend.
        hu[v] = 800.0f * (std::sin(0.3f * i + 0.2f * j) > 0.3f ? 1.0f : 0.0f) + 20.0f * g(rng);
        u[v] = 50.0f + 2.0f * k + 10.0f * g(rng);
        // An irregular field of view: a slanted half of the grid.
        mask[v] = (i + 2 * j + k > 20) ? 1 : 0;
      }
  for (const bool withBeam : { false, true })
  {
    itk::spinereg::IntensityGradientPatchLC2 lc2;
    lc2.Prepare(n, G, u, mask, 2, 3);
    lc2.SetGradientFeatures(withBeam ? itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::MagnitudeAndBeam
                                     : itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::Magnitude,
                            beam);
    ASSERT_GT(lc2.GetNumberOfPatches(), 20u);
    auto one = itk::MultiThreaderBase::New();
    one->SetMaximumNumberOfThreads(1);
    one->SetNumberOfWorkUnits(1);
    auto four = itk::MultiThreaderBase::New();
    four->SetMaximumNumberOfThreads(4);
    four->SetNumberOfWorkUnits(4);
    const double a = lc2.Evaluate(hu.data(), one);
    const double b = lc2.Evaluate(hu.data(), four);
    EXPECT_EQ(a, b) << "the value must not depend on the number of threads";
    const double ref = BruteForceIntensityGradientPatchLC2(hu, u, mask, n, spacing, beam, withBeam, 2, 3);
    EXPECT_NEAR(a, ref, 1e-6) << "with the beam feature: " << withBeam;
    EXPECT_GT(a, 0.0);
    EXPECT_LT(a, 0.5); // U is mostly noise here

    // U an exact combination of the features (plus a constant): every patch explains all of it.
    std::vector<float> exact(nv);
    for (long k = 0; k < n[2]; ++k)
      for (long j = 0; j < n[1]; ++j)
        for (long i = 0; i < n[0]; ++i)
        {
          const long v = i + n[0] * (j + n[1] * k);
          const long st[3] = { 1, n[0], n[0] * n[1] };
          const long idx[3] = { i, j, k };
          double     gr[3];
          for (unsigned d = 0; d < 3; ++d)
          {
            const long   dn = idx[d] > 0 ? st[d] : 0, up = idx[d] + 1 < n[d] ? st[d] : 0;
            const double h = (dn && up) ? 0.5 : 1.0;
            gr[d] = h * (double(hu[v + up]) - double(hu[v - dn])) / spacing[d];
          }
          const double mag = std::sqrt(gr[0] * gr[0] + gr[1] * gr[1] + gr[2] * gr[2]);
          const double along = std::max(0.0, beam[0] * gr[0] + beam[1] * gr[1] + beam[2] * gr[2]);
          exact[v] = static_cast<float>(0.05 * hu[v] + 0.3 * mag + (withBeam ? 0.7 * along : 0.0) + 12.0);
        }
    itk::spinereg::IntensityGradientPatchLC2 fit;
    fit.Prepare(n, G, exact, mask, 2, 3);
    fit.SetGradientFeatures(withBeam ? itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::MagnitudeAndBeam
                                     : itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::Magnitude,
                            beam);
    EXPECT_NEAR(fit.Evaluate(hu.data(), four), 1.0, 1e-5);
  }
  // Nothing qualifies: a clear error.
  itk::spinereg::IntensityGradientPatchLC2 none;
  std::vector<unsigned char>               empty(nv, 0);
  EXPECT_THROW(none.Prepare(n, G, u, empty, 2, 3), itk::ExceptionObject);
}

TEST(LC2Moments, FieldOfViewTotalsScoreTheVoxelsTheCTDoesNotCover)
{
  // Ten field-of-view voxels: six the CT covers (fit set), four it does not.
  const double              p[6] = { -1400, -1300, -1350, -1200, -1420, -1250 };
  const double              r[6] = { 0.1, 0.5, 0.2, 0.9, 0.0, 0.4 };
  const double              u[10] = { 10, 40, 18, 70, 5, 35, 60, 20, 90, 15 };
  itk::spinereg::LC2Moments m;
  for (int v = 0; v < 6; ++v)
  {
    m.AddFit(p[v], r[v], u[v]);
  }
  const auto covered = itk::spinereg::ComputeLC2FromMoments(m, 0.0);
  double     n = 0, su = 0, suu = 0;
  for (double x : u)
  {
    n += 1;
    su += x;
    suu += x * x;
  }
  m.SetFieldOfViewTotals(n, su, suu);
  EXPECT_DOUBLE_EQ(m.OutsideN, 4.0);
  const auto all = itk::spinereg::ComputeLC2FromMoments(m, 0.0);
  // Reference: residuals of the six fitted voxels plus the four outside ones about their own mean,
  // over the variance of all ten.
  const double outMean = (60 + 20 + 90 + 15) / 4.0;
  double       outSS = 0;
  for (int v = 6; v < 10; ++v)
  {
    outSS += (u[v] - outMean) * (u[v] - outMean);
  }
  const double mean = su / n, var = suu / n - mean * mean;
  EXPECT_NEAR(all.NumberOfVoxels, 10.0, 0.0);
  EXPECT_NEAR(all.LC2, 1.0 - (covered.SumSquaredResiduals + outSS) / (10.0 * var), 1e-9);
  // Leaving voxels out can only flatter the fit: the whole field of view scores lower here.
  EXPECT_LT(all.LC2, covered.LC2);
  // Totals that the accumulated voxels already account for add nothing.
  itk::spinereg::LC2Moments same = m;
  same.SetFieldOfViewTotals(6, 10 + 40 + 18 + 70 + 5 + 35, 100 + 1600 + 324 + 4900 + 25 + 1225);
  EXPECT_DOUBLE_EQ(same.OutsideN, 0.0);
  EXPECT_NEAR(itk::spinereg::ComputeLC2FromMoments(same, 0.0).LC2, covered.LC2, 1e-12);
}
