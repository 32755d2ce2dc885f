/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkXRayAcquisitionSimulator.h"
#include "itkSpineRegThreading.h"

#include "itkMultiThreaderBase.h"
#include "itkSpineRegIO.h"
#include "vnl/algo/vnl_determinant.h"
#include "vnl/vnl_inverse.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <random>

namespace itk
{
namespace
{
// Mass attenuation coefficients mu/rho (cm^2/g) from the NIST X-ray mass
// attenuation tables (J. H. Hubbell and S. M. Seltzer, NISTIR 5632,
// https://physics.nist.gov/PhysRefData/XrayMassCoef/): "Water, Liquid",
// "Bone, Cortical (ICRU-44)" and aluminium (Z = 13).
constexpr unsigned kTableSize = 8;
constexpr double   kTableEnergy[kTableSize] = { 20.0, 30.0, 40.0, 50.0, 60.0, 80.0, 100.0, 150.0 };
constexpr double   kWater[kTableSize] = { 0.8096, 0.3756, 0.2683, 0.2269, 0.2059, 0.1837, 0.1707, 0.1505 };
constexpr double   kBone[kTableSize] = { 4.001, 1.331, 0.6655, 0.4242, 0.3148, 0.2229, 0.1855, 0.1480 };
constexpr double   kAluminium[kTableSize] = { 3.441, 1.128, 0.5685, 0.3681, 0.2778, 0.2018, 0.1704, 0.1378 };
constexpr double   kAluminiumDensity = 2.699; // g/cm^3

double
Interpolate(const double * table, double e)
{
  if (!(e >= kTableEnergy[0] && e <= kTableEnergy[kTableSize - 1]))
  {
    itkGenericExceptionMacro(<< "XRayAcquisitionSimulator: energy " << e
                             << " keV is outside the tabulated range 20..150 keV");
  }
  unsigned i = 0;
  while (i + 2 < kTableSize && e > kTableEnergy[i + 1])
  {
    ++i;
  }
  const double t =
    (std::log(e) - std::log(kTableEnergy[i])) / (std::log(kTableEnergy[i + 1]) - std::log(kTableEnergy[i]));
  return std::exp((1.0 - t) * std::log(table[i]) + t * std::log(table[i + 1]));
}
// Separable Gaussian blur, edges replicated. sigma in pixels per axis.
void
GaussianBlur2D(std::vector<double> & img,
               SizeValueType         nu,
               SizeValueType         nv,
               double                su,
               double                sv,
               MultiThreaderBase *   mt)
{
  auto kernel = [](double sigma) {
    std::vector<double> k;
    if (!(sigma > 0.05))
    {
      k.push_back(1.0);
      return k;
    }
    const int r = static_cast<int>(std::ceil(3.0 * sigma));
    double    sum = 0.0;
    for (int i = -r; i <= r; ++i)
    {
      k.push_back(std::exp(-0.5 * i * i / (sigma * sigma)));
      sum += k.back();
    }
    for (auto & v : k)
    {
      v /= sum;
    }
    return k;
  };
  const std::vector<double> ku = kernel(su);
  const std::vector<double> kv = kernel(sv);
  std::vector<double>       tmp(img.size());
  if (ku.size() > 1)
  {
    const long r = static_cast<long>(ku.size() / 2);
    mt->ParallelizeArray(
      0,
      nv,
      [&](SizeValueType j) {
        const double * row = &img[j * nu];
        double *       out = &tmp[j * nu];
        for (long i = 0; i < static_cast<long>(nu); ++i)
        {
          double s = 0.0;
          for (long t = -r; t <= r; ++t)
          {
            const long ii = std::min<long>(std::max<long>(i + t, 0), static_cast<long>(nu) - 1);
            s += ku[t + r] * row[ii];
          }
          out[i] = s;
        }
      },
      nullptr);
    img.swap(tmp);
  }
  if (kv.size() > 1)
  {
    const long r = static_cast<long>(kv.size() / 2);
    mt->ParallelizeArray(
      0,
      nv,
      [&](SizeValueType j) {
        double * out = &tmp[j * nu];
        std::fill(out, out + nu, 0.0);
        for (long t = -r; t <= r; ++t)
        {
          const long     jj = std::min<long>(std::max<long>(static_cast<long>(j) + t, 0), static_cast<long>(nv) - 1);
          const double * row = &img[jj * nu];
          const double   w = kv[t + r];
          for (SizeValueType i = 0; i < nu; ++i)
          {
            out[i] += w * row[i];
          }
        }
      },
      nullptr);
    img.swap(tmp);
  }
}
} // namespace

double
XRayAcquisitionSimulator::WaterMassAttenuation(double energyKeV)
{
  return Interpolate(kWater, energyKeV);
}

double
XRayAcquisitionSimulator::CorticalBoneMassAttenuation(double energyKeV)
{
  return Interpolate(kBone, energyKeV);
}

double
XRayAcquisitionSimulator::AluminiumMassAttenuation(double energyKeV)
{
  return Interpolate(kAluminium, energyKeV);
}

void
XRayAcquisitionSimulator::SetSoftTissueDensity(const MaterialImageType * image)
{
  m_SoftTissue = image;
  this->Modified();
}

void
XRayAcquisitionSimulator::SetBoneDensity(const MaterialImageType * image)
{
  m_Bone = image;
  this->Modified();
}

void
XRayAcquisitionSimulator::SetGeometry(const XRayViewGeometry & geometry)
{
  geometry.Validate();
  m_Geometry = geometry;
  this->Modified();
}

void
XRayAcquisitionSimulator::SetSpectrum(const std::vector<double> & energiesKeV, const std::vector<double> & weights)
{
  if (energiesKeV.size() != weights.size())
  {
    itkExceptionMacro(<< "spectrum: " << energiesKeV.size() << " energies but " << weights.size() << " weights");
  }
  for (size_t i = 0; i < energiesKeV.size(); ++i)
  {
    if (!(energiesKeV[i] >= 20.0 && energiesKeV[i] <= 150.0) || !(weights[i] > 0.0) || !std::isfinite(weights[i]))
    {
      itkExceptionMacro(<< "spectrum: energies must be within 20..150 keV and weights finite and > 0 (bin " << i << ": "
                        << energiesKeV[i] << " keV, weight " << weights[i] << ")");
    }
  }
  m_CustomEnergies = energiesKeV;
  m_CustomWeights = weights;
  this->Modified();
}

void
XRayAcquisitionSimulator::BuildSpectrum(std::vector<double> & energies, std::vector<double> & weights) const
{
  energies.clear();
  weights.clear();
  if (!m_CustomEnergies.empty())
  {
    energies = m_CustomEnergies;
    weights = m_CustomWeights;
  }
  else
  {
    if (!(m_TubeVoltageKVp >= 40.0 && m_TubeVoltageKVp <= 150.0))
    {
      itkExceptionMacro(<< "tube voltage must be within 40..150 kVp; got " << m_TubeVoltageKVp);
    }
    if (!(m_AluminiumFiltrationMM >= 0.0) || !std::isfinite(m_AluminiumFiltrationMM))
    {
      itkExceptionMacro(<< "aluminium filtration must be finite and >= 0; got " << m_AluminiumFiltrationMM);
    }
    // Kramers' law for the bremsstrahlung photon spectrum of a thick tungsten
    // target, N(E) ~ (kVp - E) / E, hardened by the aluminium filter; 10 keV bins.
    for (double e = 25.0; e < m_TubeVoltageKVp; e += 10.0)
    {
      const double lo = e - 5.0;
      const double hi = std::min(e + 5.0, m_TubeVoltageKVp);
      const double c = 0.5 * (lo + hi);
      const double n = (m_TubeVoltageKVp - c) / c * (hi - lo) *
                       std::exp(-AluminiumMassAttenuation(c) * kAluminiumDensity * m_AluminiumFiltrationMM / 10.0);
      energies.push_back(c);
      weights.push_back(n);
    }
  }
  double sum = 0.0;
  for (double w : weights)
  {
    sum += w;
  }
  for (double & w : weights)
  {
    w /= sum;
  }
}

void
XRayAcquisitionSimulator::GetSpectrum(std::vector<double> & energiesKeV, std::vector<double> & weights) const
{
  this->BuildSpectrum(energiesKeV, weights);
}

void
XRayAcquisitionSimulator::Update()
{
  // ---- Validation.
  if (!m_SoftTissue)
  {
    itkExceptionMacro(<< "no soft-tissue density volume");
  }
  m_Geometry.Validate();
  spinereg::CheckImageIsUsable(m_SoftTissue.GetPointer(), "soft-tissue density volume");
  const auto region = m_SoftTissue->GetLargestPossibleRegion();
  if (m_SoftTissue->GetBufferedRegion() != region)
  {
    itkExceptionMacro(<< "the soft-tissue volume must be buffered over its largest region");
  }
  if (m_Bone)
  {
    spinereg::CheckImageIsUsable(m_Bone.GetPointer(), "bone density volume");
    bool same = m_Bone->GetLargestPossibleRegion() == region && m_Bone->GetBufferedRegion() == region;
    for (unsigned r = 0; r < 3 && same; ++r)
    {
      same = std::abs(m_Bone->GetOrigin()[r] - m_SoftTissue->GetOrigin()[r]) < 1e-6 &&
             std::abs(m_Bone->GetSpacing()[r] - m_SoftTissue->GetSpacing()[r]) < 1e-9;
      for (unsigned c = 0; c < 3 && same; ++c)
      {
        same = std::abs(m_Bone->GetDirection()(r, c) - m_SoftTissue->GetDirection()(r, c)) < 1e-9;
      }
    }
    if (!same)
    {
      itkExceptionMacro(<< "the bone and soft-tissue volumes must share one grid (region, origin, spacing, direction)");
    }
  }
  if (m_Supersampling < 1 || m_Supersampling > 4)
  {
    itkExceptionMacro(<< "supersampling must be 1..4; got " << m_Supersampling);
  }
  if (!(m_StepFraction >= 0.05 && m_StepFraction <= 2.0))
  {
    itkExceptionMacro(<< "step fraction must be within 0.05..2; got " << m_StepFraction);
  }
  if (!(m_PhotonsPerPixel >= 0.0) || !std::isfinite(m_PhotonsPerPixel) || m_PhotonsPerPixel > 1e12)
  {
    itkExceptionMacro(<< "photons per pixel must be finite, 0 (noiseless) or positive; got " << m_PhotonsPerPixel);
  }
  if (!(m_ScatterToPrimaryRatio >= 0.0) || m_ScatterToPrimaryRatio > 10.0 || !(m_ScatterSigmaMM > 0.0) ||
      !std::isfinite(m_ScatterSigmaMM))
  {
    itkExceptionMacro(<< "scatter: ratio must be within 0..10 and sigma finite and > 0; got " << m_ScatterToPrimaryRatio
                      << ", " << m_ScatterSigmaMM);
  }
  if (!(m_DetectorBlurSigmaMM >= 0.0) || !std::isfinite(m_DetectorBlurSigmaMM))
  {
    itkExceptionMacro(<< "detector blur sigma must be finite and >= 0; got " << m_DetectorBlurSigmaMM);
  }
  std::vector<double> energies, weights;
  this->BuildSpectrum(energies, weights);
  if (energies.empty())
  {
    itkExceptionMacro(<< "the spectrum is empty");
  }
  const unsigned      nb = static_cast<unsigned>(energies.size());
  std::vector<double> muW(nb), muB(nb), wE(nb);
  double              i0 = 0.0;
  for (unsigned b = 0; b < nb; ++b)
  {
    // per mm of path per g/cm^3: mu/rho (cm^2/g) / 10.
    muW[b] = WaterMassAttenuation(energies[b]) / 10.0;
    muB[b] = CorticalBoneMassAttenuation(energies[b]) / 10.0;
    wE[b] = weights[b] * energies[b];
    i0 += wE[b];
  }
  for (unsigned b = 0; b < nb; ++b)
  {
    wE[b] /= i0; // energy fraction per bin, sums to 1
  }

  // ---- Grid: physical <-> continuous index.
  const auto   size = region.GetSize();
  const long   n[3] = { static_cast<long>(size[0]), static_cast<long>(size[1]), static_cast<long>(size[2]) };
  const auto & org = m_SoftTissue->GetOrigin();
  vnl_matrix_fixed<double, 3, 3> A;
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      A(r, c) = m_SoftTissue->GetDirection()(r, c) * m_SoftTissue->GetSpacing()[c];
    }
  }
  if (std::abs(vnl_determinant(A)) < 1e-12)
  {
    itkExceptionMacro(<< "the material volume has a singular direction matrix");
  }
  const vnl_matrix_fixed<double, 3, 3> Ai = vnl_inverse(A);
  const float *                        soft = m_SoftTissue->GetBufferPointer();
  const float *                        bone = m_Bone ? m_Bone->GetBufferPointer() : nullptr;

  // Index boxes of the non-empty voxels (any material, and bone): rays are
  // clipped to the first, bone is only sampled inside the second.
  long lo[3] = { n[0], n[1], n[2] }, hi[3] = { -1, -1, -1 };
  long blo[3] = { n[0], n[1], n[2] }, bhi[3] = { -1, -1, -1 };
  {
    SizeValueType off = 0;
    for (long k = 0; k < n[2]; ++k)
    {
      for (long j = 0; j < n[1]; ++j)
      {
        for (long i = 0; i < n[0]; ++i, ++off)
        {
          if (soft[off] < 0.0f || (bone && bone[off] < 0.0f))
          {
            itkExceptionMacro(<< "negative density at voxel offset " << off);
          }
          const bool hasBone = bone && bone[off] > 0.0f;
          if (soft[off] > 0.0f || hasBone)
          {
            const long c[3] = { i, j, k };
            for (unsigned d = 0; d < 3; ++d)
            {
              lo[d] = std::min(lo[d], c[d]);
              hi[d] = std::max(hi[d], c[d]);
              if (hasBone)
              {
                blo[d] = std::min(blo[d], c[d]);
                bhi[d] = std::max(bhi[d], c[d]);
              }
            }
          }
        }
      }
    }
  }
  const bool emptyVolume = hi[0] < 0;
  const bool noBone = bhi[0] < 0;
  double     boxLo[3], boxHi[3], boneLo[3], boneHi[3];
  for (unsigned d = 0; d < 3; ++d)
  {
    boxLo[d] = std::max(lo[d] - 1.0, -0.5);
    boxHi[d] = std::min(hi[d] + 1.0, n[d] - 0.5);
    boneLo[d] = std::max(blo[d] - 1.0, -0.5);
    boneHi[d] = std::min(bhi[d] + 1.0, n[d] - 0.5);
  }
  // Clips lambda in [l0, l1] to a box in index space; false if it misses.
  auto clip = [](const double * cs, const double * cd, const double * bl, const double * bh, double & l0, double & l1) {
    for (unsigned d = 0; d < 3; ++d)
    {
      const double dir = cd[d] - cs[d];
      if (std::abs(dir) < 1e-12)
      {
        if (cs[d] < bl[d] || cs[d] > bh[d])
        {
          return false;
        }
        continue;
      }
      double ta = (bl[d] - cs[d]) / dir;
      double tb = (bh[d] - cs[d]) / dir;
      if (ta > tb)
      {
        std::swap(ta, tb);
      }
      l0 = std::max(l0, ta);
      l1 = std::min(l1, tb);
      if (!(l0 < l1))
      {
        return false;
      }
    }
    return true;
  };
  const double minSpacing =
    std::min({ m_SoftTissue->GetSpacing()[0], m_SoftTissue->GetSpacing()[1], m_SoftTissue->GetSpacing()[2] });
  const double step = m_StepFraction * minSpacing;

  const SizeValueType nu = m_Geometry.GetSize()[0];
  const SizeValueType nv = m_Geometry.GetSize()[1];
  const SizeValueType np = nu * nv;
  const unsigned      ss = m_Supersampling;
  const auto          src = m_Geometry.GetSource();
  double              cs[3];
  for (unsigned r = 0; r < 3; ++r)
  {
    cs[r] = Ai(r, 0) * (src[0] - org[0]) + Ai(r, 1) * (src[1] - org[1]) + Ai(r, 2) * (src[2] - org[2]);
  }
  const SizeValueType sx = 1, sy = size[0], sz = size[0] * size[1];

  std::vector<float>         trans(static_cast<size_t>(nb) * np); // mean transmission per bin, pixel-major
  std::vector<double>        primary(np);
  std::atomic<SizeValueType> hits{ 0 };
  auto                       mt = spinereg::MakeThreader(m_NumberOfWorkUnits);

  // ---- Primary: march every sub-ray.
  mt->ParallelizeArray(
    0,
    nv,
    [&](SizeValueType j) {
      std::vector<double> tsum(nb);
      SizeValueType       rowHits = 0;
      for (SizeValueType i = 0; i < nu; ++i)
      {
        std::fill(tsum.begin(), tsum.end(), 0.0);
        for (unsigned a = 0; a < ss; ++a)
        {
          for (unsigned b = 0; b < ss; ++b)
          {
            const double du = (b + 0.5) / ss - 0.5;
            const double dv = (a + 0.5) / ss - 0.5;
            const auto   det = m_Geometry.GetDetectorPoint(i + du, j + dv);
            double       cd[3];
            for (unsigned r = 0; r < 3; ++r)
            {
              cd[r] = Ai(r, 0) * (det[0] - org[0]) + Ai(r, 1) * (det[1] - org[1]) + Ai(r, 2) * (det[2] - org[2]);
            }
            const double length = det.EuclideanDistanceTo(src);
            double       l0 = 0.0, l1 = 1.0;
            const bool   inside = !emptyVolume && clip(cs, cd, boxLo, boxHi, l0, l1);
            double       b0 = l0, b1 = l1;
            const bool   sampleBone = inside && bone && !noBone && clip(cs, cd, boneLo, boneHi, b0, b1);
            double       aSoft = 0.0, aBone = 0.0;
            if (inside)
            {
              const double segment = (l1 - l0) * length;
              const long   steps = std::max<long>(1, static_cast<long>(std::ceil(segment / step)));
              const double dl = segment / steps;
              const double dlam = (l1 - l0) / steps;
              for (long s = 0; s < steps; ++s)
              {
                const double lam = l0 + (s + 0.5) * dlam;
                double       x[3];
                long         i0[3], i1[3];
                double       f[3];
                for (unsigned d = 0; d < 3; ++d)
                {
                  x[d] = cs[d] + lam * (cd[d] - cs[d]);
                  const double fl = std::floor(x[d]);
                  f[d] = x[d] - fl;
                  i0[d] = std::min<long>(std::max<long>(static_cast<long>(fl), 0), n[d] - 1);
                  i1[d] = std::min<long>(std::max<long>(static_cast<long>(fl) + 1, 0), n[d] - 1);
                }
                const SizeValueType o000 = i0[0] * sx + i0[1] * sy + i0[2] * sz;
                const SizeValueType o100 = i1[0] * sx + i0[1] * sy + i0[2] * sz;
                const SizeValueType o010 = i0[0] * sx + i1[1] * sy + i0[2] * sz;
                const SizeValueType o110 = i1[0] * sx + i1[1] * sy + i0[2] * sz;
                const SizeValueType o001 = i0[0] * sx + i0[1] * sy + i1[2] * sz;
                const SizeValueType o101 = i1[0] * sx + i0[1] * sy + i1[2] * sz;
                const SizeValueType o011 = i0[0] * sx + i1[1] * sy + i1[2] * sz;
                const SizeValueType o111 = i1[0] * sx + i1[1] * sy + i1[2] * sz;
                const double        w000 = (1 - f[0]) * (1 - f[1]) * (1 - f[2]);
                const double        w100 = f[0] * (1 - f[1]) * (1 - f[2]);
                const double        w010 = (1 - f[0]) * f[1] * (1 - f[2]);
                const double        w110 = f[0] * f[1] * (1 - f[2]);
                const double        w001 = (1 - f[0]) * (1 - f[1]) * f[2];
                const double        w101 = f[0] * (1 - f[1]) * f[2];
                const double        w011 = (1 - f[0]) * f[1] * f[2];
                const double        w111 = f[0] * f[1] * f[2];
                aSoft += w000 * soft[o000] + w100 * soft[o100] + w010 * soft[o010] + w110 * soft[o110] +
                         w001 * soft[o001] + w101 * soft[o101] + w011 * soft[o011] + w111 * soft[o111];
                if (sampleBone && lam >= b0 && lam <= b1)
                {
                  aBone += w000 * bone[o000] + w100 * bone[o100] + w010 * bone[o010] + w110 * bone[o110] +
                           w001 * bone[o001] + w101 * bone[o101] + w011 * bone[o011] + w111 * bone[o111];
                }
              }
              aSoft *= dl;
              aBone *= dl;
            }
            if (aSoft > 0.0 || aBone > 0.0)
            {
              ++rowHits;
            }
            for (unsigned e = 0; e < nb; ++e)
            {
              tsum[e] += std::exp(-(muW[e] * aSoft + muB[e] * aBone));
            }
          }
        }
        const SizeValueType p = j * nu + i;
        double              ip = 0.0;
        for (unsigned e = 0; e < nb; ++e)
        {
          const double t = tsum[e] / (ss * ss);
          trans[static_cast<size_t>(e) * np + p] = static_cast<float>(t);
          ip += wE[e] * t;
        }
        primary[p] = ip;
      }
      hits += rowHits;
    },
    nullptr);
  m_FractionOfRaysHittingVolume = static_cast<double>(hits.load()) / (static_cast<double>(np) * ss * ss);
  if (m_FractionOfRaysHittingVolume == 0.0 && m_ThrowIfViewMissesVolume)
  {
    itkExceptionMacro(<< "the X-ray view misses the volume: none of its " << np * ss * ss
                      << " rays crosses a non-empty voxel (check the view geometry and the poses)");
  }

  const auto & spacing = m_Geometry.GetSpacing();
  // ---- Scatter: S = SPR * G(I_p) * G(1 - I_p).
  std::vector<double> scatter(np, 0.0);
  if (m_ScatterToPrimaryRatio > 0.0)
  {
    std::vector<double> g1(primary);
    std::vector<double> g2(np);
    for (SizeValueType p = 0; p < np; ++p)
    {
      g2[p] = 1.0 - primary[p];
    }
    GaussianBlur2D(g1, nu, nv, m_ScatterSigmaMM / spacing[0], m_ScatterSigmaMM / spacing[1], mt);
    GaussianBlur2D(g2, nu, nv, m_ScatterSigmaMM / spacing[0], m_ScatterSigmaMM / spacing[1], mt);
    for (SizeValueType p = 0; p < np; ++p)
    {
      scatter[p] = m_ScatterToPrimaryRatio * g1[p] * std::max(g2[p], 0.0);
    }
  }

  // ---- Quanta: Poisson per bin (seeded per row), energy-integrating detector.
  std::vector<double> signal(np);
  const double        n0 = m_PhotonsPerPixel;
  const unsigned      seed = m_Seed;
  mt->ParallelizeArray(
    0,
    nv,
    [&](SizeValueType j) {
      std::seed_seq seq{ seed, static_cast<unsigned>(j), 0xA7u };
      std::mt19937  rng(seq);
      for (SizeValueType i = 0; i < nu; ++i)
      {
        const SizeValueType p = j * nu + i;
        const double        boost = primary[p] > 0.0 ? 1.0 + scatter[p] / primary[p] : 1.0;
        if (n0 > 0.0)
        {
          double s = 0.0;
          for (unsigned e = 0; e < nb; ++e)
          {
            const double mean = n0 * weights[e] * trans[static_cast<size_t>(e) * np + p] * boost;
            if (mean > 0.0)
            {
              std::poisson_distribution<long> pd(mean);
              s += energies[e] * static_cast<double>(pd(rng));
            }
          }
          signal[p] = s / (n0 * i0);
        }
        else
        {
          signal[p] = primary[p] + scatter[p];
        }
      }
    },
    nullptr);

  // ---- Detector blur, then log conversion against the (noiseless) flat field.
  GaussianBlur2D(signal, nu, nv, m_DetectorBlurSigmaMM / spacing[0], m_DetectorBlurSigmaMM / spacing[1], mt);
  auto         out = m_Geometry.AllocateImage();
  auto         prim = m_Geometry.AllocateImage();
  const double floorValue = n0 > 0.0 ? 0.5 / n0 : 1e-12;
  float *      ob = out->GetBufferPointer();
  float *      pb = prim->GetBufferPointer();
  for (SizeValueType p = 0; p < np; ++p)
  {
    ob[p] = static_cast<float>(-std::log(std::max(signal[p], floorValue)));
    pb[p] = static_cast<float>(-std::log(std::max(primary[p], 1e-300)));
  }
  m_Output = out;
  m_Primary = prim;
}

XRayAcquisitionSimulator::OutputImageType *
XRayAcquisitionSimulator::GetOutput() const
{
  if (!m_Output)
  {
    itkExceptionMacro(<< "GetOutput() before Update()");
  }
  return m_Output.GetPointer();
}

XRayAcquisitionSimulator::OutputImageType *
XRayAcquisitionSimulator::GetPrimaryLineIntegral() const
{
  if (!m_Primary)
  {
    itkExceptionMacro(<< "GetPrimaryLineIntegral() before Update()");
  }
  return m_Primary.GetPointer();
}

void
XRayAcquisitionSimulator::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Geometry: " << m_Geometry << std::endl;
  os << indent << "TubeVoltageKVp: " << m_TubeVoltageKVp << std::endl;
  os << indent << "AluminiumFiltrationMM: " << m_AluminiumFiltrationMM << std::endl;
  os << indent << "CustomSpectrumBins: " << m_CustomEnergies.size() << std::endl;
  os << indent << "PhotonsPerPixel: " << m_PhotonsPerPixel << std::endl;
  os << indent << "ScatterToPrimaryRatio: " << m_ScatterToPrimaryRatio << std::endl;
  os << indent << "ScatterSigmaMM: " << m_ScatterSigmaMM << std::endl;
  os << indent << "DetectorBlurSigmaMM: " << m_DetectorBlurSigmaMM << std::endl;
  os << indent << "Supersampling: " << m_Supersampling << std::endl;
  os << indent << "StepFraction: " << m_StepFraction << std::endl;
  os << indent << "Seed: " << m_Seed << std::endl;
  os << indent << "NumberOfWorkUnits: " << m_NumberOfWorkUnits << std::endl;
  os << indent << "ThrowIfViewMissesVolume: " << m_ThrowIfViewMissesVolume << std::endl;
  os << indent << "FractionOfRaysHittingVolume: " << m_FractionOfRaysHittingVolume << std::endl;
}

} // namespace itk
