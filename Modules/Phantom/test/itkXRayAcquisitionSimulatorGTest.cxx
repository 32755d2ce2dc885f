/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkXRayAcquisitionSimulator.h"

#include "itkImageRegionIteratorWithIndex.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

using itk::XRayAcquisitionSimulator;
using itk::XRayViewGeometry;
using MaterialImageType = XRayAcquisitionSimulator::MaterialImageType;

namespace
{
// A cube of n^3 voxels of 1 mm centred on the origin, filled with `value`
// where every index-space coordinate is within halfSide mm of the centre.
MaterialImageType::Pointer
Cube(unsigned n, double halfSide, float value, double rotationDegrees = 0.0)
{
  auto                        img = MaterialImageType::New();
  MaterialImageType::SizeType size;
  size.Fill(n);
  img->SetRegions(size);
  MaterialImageType::DirectionType D;
  D.SetIdentity();
  const double a = rotationDegrees * M_PI / 180.0;
  D(0, 0) = std::cos(a);
  D(0, 1) = -std::sin(a);
  D(1, 0) = std::sin(a);
  D(1, 1) = std::cos(a);
  img->SetDirection(D);
  // Origin so that the grid centre is the physical origin.
  MaterialImageType::PointType o;
  for (unsigned r = 0; r < 3; ++r)
  {
    o[r] = 0.0;
    for (unsigned c = 0; c < 3; ++c)
    {
      o[r] -= D(r, c) * 0.5 * (n - 1.0);
    }
  }
  img->SetOrigin(o);
  img->Allocate();
  itk::ImageRegionIteratorWithIndex<MaterialImageType> it(img, img->GetLargestPossibleRegion());
  for (; !it.IsAtEnd(); ++it)
  {
    bool inside = true;
    for (unsigned d = 0; d < 3; ++d)
    {
      inside = inside && std::abs(it.GetIndex()[d] - 0.5 * (n - 1.0)) < halfSide;
    }
    it.Set(inside ? value : 0.0f);
  }
  return img;
}

XRayViewGeometry
View(unsigned size, double spacing, double isoX = 0.0)
{
  XRayViewGeometry::CArmParameters p;
  p.DetectorSize[0] = size;
  p.DetectorSize[1] = size;
  p.DetectorSpacing.Fill(spacing);
  p.Isocenter[0] = isoX;
  return XRayViewGeometry::FromCArm(p); // AP: rays along +y
}

XRayAcquisitionSimulator::Pointer
Ideal(const MaterialImageType * soft, const MaterialImageType * bone, const XRayViewGeometry & view)
{
  auto s = XRayAcquisitionSimulator::New();
  s->SetSoftTissueDensity(soft);
  s->SetBoneDensity(bone);
  s->SetGeometry(view);
  s->SetPhotonsPerPixel(0.0);
  s->SetScatterToPrimaryRatio(0.0);
  s->SetDetectorBlurSigmaMM(0.0);
  s->SetSupersampling(1);
  s->SetStepFraction(0.25);
  return s;
}

float
Centre(const XRayAcquisitionSimulator::OutputImageType * img)
{
  const auto                                           size = img->GetLargestPossibleRegion().GetSize();
  XRayAcquisitionSimulator::OutputImageType::IndexType idx;
  idx[0] = size[0] / 2;
  idx[1] = size[1] / 2;
  return img->GetPixel(idx);
}

void
MeanVariance(const std::vector<double> & r, double & mean, double & var)
{
  mean = 0.0;
  for (double x : r)
  {
    mean += x;
  }
  mean /= r.size();
  var = 0.0;
  for (double x : r)
  {
    var += (x - mean) * (x - mean);
  }
  var /= (r.size() - 1);
}
} // namespace

TEST(XRayAcquisitionSimulator, TablesAndSpectrum)
{
  EXPECT_DOUBLE_EQ(XRayAcquisitionSimulator::WaterMassAttenuation(60.0), 0.2059);
  EXPECT_DOUBLE_EQ(XRayAcquisitionSimulator::CorticalBoneMassAttenuation(40.0), 0.6655);
  double prevW = 1e9, prevB = 1e9;
  for (double e = 20.0; e <= 100.0; e += 5.0)
  {
    const double w = XRayAcquisitionSimulator::WaterMassAttenuation(e);
    const double b = XRayAcquisitionSimulator::CorticalBoneMassAttenuation(e);
    EXPECT_LT(w, prevW);
    EXPECT_LT(b, prevB);
    EXPECT_GT(b, w); // bone attenuates more per gram (below ~120 keV, where Compton dominates)
    prevW = w;
    prevB = b;
  }
  EXPECT_THROW(XRayAcquisitionSimulator::WaterMassAttenuation(10.0), itk::ExceptionObject);
  auto                s = XRayAcquisitionSimulator::New();
  std::vector<double> e, w;
  s->GetSpectrum(e, w);
  ASSERT_GE(e.size(), 4u);
  double sum = 0.0, mean = 0.0;
  for (size_t i = 0; i < e.size(); ++i)
  {
    EXPECT_LT(e[i], 100.0);
    sum += w[i];
    mean += w[i] * e[i];
  }
  EXPECT_NEAR(sum, 1.0, 1e-12);
  // A filtered 100 kVp tungsten spectrum has a mean energy of ~45-60 keV.
  EXPECT_GT(mean, 45.0);
  EXPECT_LT(mean, 60.0);
  EXPECT_THROW(s->SetSpectrum({ 60.0 }, { 0.0 }), itk::ExceptionObject);
  EXPECT_THROW(s->SetSpectrum({ 200.0 }, { 1.0 }), itk::ExceptionObject);
  EXPECT_THROW(s->SetSpectrum({ 60.0, 70.0 }, { 1.0 }), itk::ExceptionObject);
}

TEST(XRayAcquisitionSimulator, MonoenergeticLineIntegralOfACube)
{
  // 40 mm of water at 60 keV: p = mu/rho * rho * L = 0.2059 cm^2/g * 4 cm.
  auto water = Cube(64, 20.0, 1.0f);
  auto sim = Ideal(water, nullptr, View(33, 1.0));
  sim->SetSpectrum({ 60.0 }, { 1.0 });
  sim->Update();
  EXPECT_NEAR(Centre(sim->GetOutput()), 0.2059 * 4.0, 0.004);
  EXPECT_NEAR(sim->GetFractionOfRaysHittingVolume(), 1.0, 1e-12);
  // The same cube on a grid whose direction is rotated by 30 degrees about z:
  // the central ray's chord is 40 / cos(30 deg).
  auto rotated = Cube(64, 20.0, 1.0f, 30.0);
  auto sim2 = Ideal(rotated, nullptr, View(33, 1.0));
  sim2->SetSpectrum({ 60.0 }, { 1.0 });
  sim2->Update();
  EXPECT_NEAR(Centre(sim2->GetOutput()), 0.2059 * 4.0 / std::cos(M_PI / 6.0), 0.006);
}

TEST(XRayAcquisitionSimulator, BeamHardeningUnderestimatesThickBone)
{
  auto thin = Cube(64, 5.0, 1.85f);
  auto thick = Cube(64, 20.0, 1.85f);
  auto zero = Cube(64, 0.0, 0.0f);
  zero->GetBufferPointer()[0] = 1e-3f; // not empty
  auto run = [&](const MaterialImageType * bone, bool mono) {
    auto s = Ideal(zero, bone, View(33, 1.0));
    if (mono)
    {
      s->SetSpectrum({ 60.0 }, { 1.0 });
    }
    s->Update();
    return static_cast<double>(Centre(s->GetOutput()));
  };
  const double monoThin = run(thin, true);
  const double monoThick = run(thick, true);
  EXPECT_NEAR(monoThick / monoThin, 4.0, 0.02);
  const double polyThin = run(thin, false);
  const double polyThick = run(thick, false);
  // Beam hardening: the thick bone's line integral falls short of 4x the thin one.
  EXPECT_LT(polyThick, 0.93 * 4.0 * polyThin);
  EXPECT_GT(polyThick, 2.5 * polyThin);
  // And agrees with -log(sum_E w_E E exp(-mu_b(E) rho L)) / (sum_E w_E E).
  auto                s = XRayAcquisitionSimulator::New();
  std::vector<double> e, w;
  s->GetSpectrum(e, w);
  auto expected = [&](double L) {
    double num = 0.0, den = 0.0;
    for (size_t i = 0; i < e.size(); ++i)
    {
      num += w[i] * e[i] * std::exp(-XRayAcquisitionSimulator::CorticalBoneMassAttenuation(e[i]) * 1.85 * L / 10.0);
      den += w[i] * e[i];
    }
    return -std::log(num / den);
  };
  EXPECT_NEAR(polyThin, expected(10.0), 0.01 * expected(10.0));
  EXPECT_NEAR(polyThick, expected(40.0), 0.01 * expected(40.0));
}

TEST(XRayAcquisitionSimulator, PoissonNoiseFollowsPhotonCount)
{
  auto water = Cube(64, 40.0, 1.0f); // fills the grid: 64 mm of water on every ray
  auto run = [&](double n0, double blur, bool mono, std::vector<double> & residual, double & expectedVar) {
    auto s = Ideal(water, nullptr, View(65, 0.5));
    if (mono)
    {
      s->SetSpectrum({ 60.0 }, { 1.0 });
    }
    s->SetPhotonsPerPixel(n0);
    s->SetDetectorBlurSigmaMM(blur);
    s->SetSeed(11);
    s->Update();
    std::vector<double> e, w;
    s->GetSpectrum(e, w);
    const auto * out = s->GetOutput()->GetBufferPointer();
    const auto * pri = s->GetPrimaryLineIntegral()->GetBufferPointer();
    const auto   n = s->GetOutput()->GetBufferedRegion().GetNumberOfPixels();
    residual.resize(n);
    expectedVar = 0.0;
    const double p = pri[n / 2];
    // Variance of -log of a compound-Poisson energy signal.
    double m1 = 0, m2 = 0, i0 = 0;
    for (size_t i = 0; i < e.size(); ++i)
    {
      const double t = std::exp(-XRayAcquisitionSimulator::WaterMassAttenuation(e[i]) * 6.4);
      m1 += w[i] * t * e[i];
      m2 += w[i] * t * e[i] * e[i];
      i0 += w[i] * e[i];
    }
    expectedVar = m2 / (n0 * m1 * m1);
    for (size_t i = 0; i < n; ++i)
    {
      residual[i] = out[i] - pri[i];
    }
    if (mono)
    {
      EXPECT_NEAR(expectedVar, std::exp(p) / n0, 0.01 * expectedVar);
    }
  };
  std::vector<double> r;
  double              ev, mean, var;
  run(1e4, 0.0, true, r, ev);
  MeanVariance(r, mean, var);
  EXPECT_NEAR(var / ev, 1.0, 0.1);
  EXPECT_NEAR(mean, 0.0, 4.0 * std::sqrt(ev / r.size()) + 0.5 * ev);
  const double var1 = var;
  run(4e4, 0.0, true, r, ev);
  MeanVariance(r, mean, var);
  EXPECT_NEAR(var / ev, 1.0, 0.1);
  EXPECT_NEAR(var1 / var, 4.0, 0.5);
  // Polychromatic, energy-integrating: compound Poisson.
  run(2e4, 0.0, false, r, ev);
  MeanVariance(r, mean, var);
  EXPECT_NEAR(var / ev, 1.0, 0.1);
  // A Gaussian PSF of sigma = 1 pixel leaves 1 / (4 pi) of white noise's variance.
  run(2e4, 0.5, false, r, ev);
  MeanVariance(r, mean, var);
  EXPECT_NEAR(var / ev, 1.0 / (4.0 * M_PI), 0.015);
}

TEST(XRayAcquisitionSimulator, ScatterAddsLowFrequencySignal)
{
  auto water = Cube(64, 40.0, 1.0f);
  auto s = Ideal(water, nullptr, View(33, 1.0));
  s->SetSpectrum({ 60.0 }, { 1.0 });
  s->SetScatterToPrimaryRatio(0.25);
  s->Update();
  const double p = Centre(s->GetPrimaryLineIntegral());
  const double t = std::exp(-p);
  // Broad uniform object: S / P = SPR * (1 - T).
  EXPECT_NEAR(Centre(s->GetOutput()), p - std::log(1.0 + 0.25 * (1.0 - t)), 0.003);
  EXPECT_LT(Centre(s->GetOutput()), p);
}

TEST(XRayAcquisitionSimulator, ViewMissingTheVolume)
{
  auto water = Cube(32, 10.0, 1.0f);
  auto s = Ideal(water, nullptr, View(17, 1.0, 400.0));
  EXPECT_THROW(s->Update(), itk::ExceptionObject);
  s->ThrowIfViewMissesVolumeOff();
  s->SetPhotonsPerPixel(1e5);
  s->Update();
  EXPECT_EQ(s->GetFractionOfRaysHittingVolume(), 0.0);
  const auto * out = s->GetOutput()->GetBufferPointer();
  const auto   n = s->GetOutput()->GetBufferedRegion().GetNumberOfPixels();
  double       mean = 0.0, maxAbs = 0.0;
  for (size_t i = 0; i < n; ++i)
  {
    mean += out[i] / n;
    maxAbs = std::max(maxAbs, std::abs(static_cast<double>(out[i])));
  }
  EXPECT_NEAR(mean, 0.0, 2e-3);
  EXPECT_LT(maxAbs, 0.02); // ~4.5 sigma of 1e5-photon noise
  // An all-zero volume is missed by every ray too.
  auto empty = Cube(32, 0.0, 0.0f);
  auto e = Ideal(empty, nullptr, View(17, 1.0));
  EXPECT_THROW(e->Update(), itk::ExceptionObject);
}

TEST(XRayAcquisitionSimulator, DeterministicForSeedAndThreads)
{
  auto water = Cube(48, 20.0, 1.0f);
  auto bone = Cube(48, 6.0, 1.85f);
  auto run = [&](unsigned seed, unsigned threads) {
    auto s = XRayAcquisitionSimulator::New();
    s->SetSoftTissueDensity(water);
    s->SetBoneDensity(bone);
    s->SetGeometry(View(40, 1.0));
    s->SetSeed(seed);
    s->SetNumberOfWorkUnits(threads);
    s->SetScatterSigmaMM(8.0);
    s->Update();
    const auto * b = s->GetOutput()->GetBufferPointer();
    return std::vector<float>(b, b + s->GetOutput()->GetBufferedRegion().GetNumberOfPixels());
  };
  const auto a = run(5, 1);
  EXPECT_EQ(a, run(5, 2));
  const auto c = run(6, 2);
  size_t     differ = 0;
  for (size_t i = 0; i < a.size(); ++i)
  {
    differ += a[i] != c[i];
  }
  EXPECT_GT(differ, a.size() / 2);
}

TEST(XRayAcquisitionSimulator, RejectsBadInput)
{
  auto s = XRayAcquisitionSimulator::New();
  EXPECT_THROW(s->Update(), itk::ExceptionObject); // no volume
  auto water = Cube(16, 5.0, 1.0f);
  s->SetSoftTissueDensity(water);
  EXPECT_THROW(s->Update(), itk::ExceptionObject); // no geometry
  s->SetGeometry(View(9, 1.0));
  auto other = Cube(17, 5.0, 1.0f);
  s->SetBoneDensity(other);
  EXPECT_THROW(s->Update(), itk::ExceptionObject); // grids differ
  s->SetBoneDensity(nullptr);
  water->GetBufferPointer()[3] = std::nanf("");
  EXPECT_THROW(s->Update(), itk::ExceptionObject); // NaN
  water->GetBufferPointer()[3] = -1.0f;
  EXPECT_THROW(s->Update(), itk::ExceptionObject); // negative density
  water->GetBufferPointer()[3] = 0.0f;
  s->SetSupersampling(0);
  EXPECT_THROW(s->Update(), itk::ExceptionObject);
  s->SetSupersampling(2);
  s->SetTubeVoltageKVp(30.0);
  EXPECT_THROW(s->Update(), itk::ExceptionObject);
  s->SetTubeVoltageKVp(100.0);
  s->SetPhotonsPerPixel(-1.0);
  EXPECT_THROW(s->Update(), itk::ExceptionObject);
  s->SetPhotonsPerPixel(1e4);
  EXPECT_NO_THROW(s->Update());
  EXPECT_EQ(s->GetOutput()->GetLargestPossibleRegion().GetSize()[0], 9u);
}
