/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundAcquisitionSimulator.h"
#include "itkSpineRegThreading.h"

#include "itkMultiThreaderBase.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegRigidPose.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <complex>
#include <random>

namespace itk
{
namespace
{
using Tissue = SpinePhantomGenerator::Tissue;
using Complex = std::complex<float>;

/** Echogenicity (relative scatterer amplitude) and scatterer density (probability
 * per voxel) of each tissue class, in SpinePhantomGenerator::Tissue order. */
constexpr double kEcho[SpinePhantomGenerator::NumberOfTissues] = {
  0.0, 1.0, 0.35, 0.65, 0.5, 0.04, 0.55, 0.3, 0.5, 0.5
};
constexpr double kDensity[SpinePhantomGenerator::NumberOfTissues] = {
  0.0, 0.9, 0.35, 0.7, 0.6, 0.05, 0.6, 0.4, 0.5, 0.5
};

bool
IsBone(unsigned char t)
{
  return t == static_cast<unsigned char>(Tissue::CancellousBone) ||
         t == static_cast<unsigned char>(Tissue::CorticalBone);
}
/** Separable convolution of the complex field along one grid axis with a (complex) kernel. */
void
ConvolveAxis(std::vector<Complex> &       field,
             const long *                 n,
             unsigned                     axis,
             const std::vector<Complex> & kernel,
             MultiThreaderBase *          mt)
{
  const long r = static_cast<long>(kernel.size() / 2);
  if (r == 0)
  {
    return;
  }
  const long     st[3] = { 1, n[0], n[0] * n[1] };
  const unsigned a = axis == 0 ? 1 : 0;
  const unsigned b = axis == 2 ? 1 : 2;
  const long     len = n[axis];
  mt->ParallelizeArray(
    0,
    static_cast<SizeValueType>(n[a] * n[b]),
    [&](SizeValueType line) {
      const long           ia = static_cast<long>(line) % n[a], ib = static_cast<long>(line) / n[a];
      Complex *            p = field.data() + ia * st[a] + ib * st[b];
      std::vector<Complex> in(len), out(len);
      for (long i = 0; i < len; ++i)
      {
        in[i] = p[i * st[axis]];
      }
      for (long i = 0; i < len; ++i)
      {
        Complex s(0.0f, 0.0f);
        for (long e = -r; e <= r; ++e)
        {
          const long j = i - e;
          if (j >= 0 && j < len)
          {
            s += kernel[e + r] * in[j];
          }
        }
        out[i] = s;
      }
      for (long i = 0; i < len; ++i)
      {
        p[i * st[axis]] = out[i];
      }
    },
    nullptr);
}

std::vector<Complex>
GaussianKernel(double sigmaVoxels, double carrierCyclesPerVoxel)
{
  if (sigmaVoxels < 0.2)
  {
    return { Complex(1.0f, 0.0f) };
  }
  const long           r = static_cast<long>(std::ceil(3.0 * sigmaVoxels));
  std::vector<Complex> k(2 * r + 1);
  double               sum = 0.0;
  for (long i = -r; i <= r; ++i)
  {
    const double g = std::exp(-0.5 * i * i / (sigmaVoxels * sigmaVoxels));
    sum += g;
    const double ph = 2.0 * Math::pi * carrierCyclesPerVoxel * i;
    k[i + r] = Complex(static_cast<float>(g * std::cos(ph)), static_cast<float>(g * std::sin(ph)));
  }
  for (auto & v : k)
  {
    v /= static_cast<float>(sum);
  }
  return k;
}
} // namespace

void
UltrasoundAcquisitionSimulator::SetPreset(SizePreset preset)
{
  m_SpacingMM = preset == SizePreset::Full ? 0.8 : 1.6;
  this->Modified();
}

void
UltrasoundAcquisitionSimulator::Update()
{
  if (!m_Generator)
  {
    itkExceptionMacro(<< "ultrasound acquisition: no phantom generator set");
  }
  if (!m_Truth.Global)
  {
    itkExceptionMacro(<< "ultrasound acquisition: no ground truth (global pose) set");
  }
  auto check = [this](bool ok, const char * what) {
    if (!ok)
    {
      itkExceptionMacro(<< "ultrasound acquisition: " << what);
    }
  };
  check(std::isfinite(m_SpacingMM) && m_SpacingMM >= 0.2 && m_SpacingMM <= 4.0, "spacing must be within 0.2..4 mm");
  check(std::isfinite(m_LateralWidthMM) && m_LateralWidthMM >= 10.0 && m_LateralWidthMM <= 300.0,
        "lateral width must be within 10..300 mm");
  check(std::isfinite(m_DepthMM) && m_DepthMM >= 10.0 && m_DepthMM <= 300.0, "depth must be within 10..300 mm");
  check(std::isfinite(m_BeamTiltDegrees) && std::abs(m_BeamTiltDegrees) <= 45.0, "beam tilt must be within +-45 deg");
  check(m_FrequencyMHz > 0.5 && m_FrequencyMHz < 30.0, "frequency must be within 0.5..30 MHz");
  check(m_AttenuationDBPerCmMHz >= 0.0 && m_AttenuationDBPerCmMHz < 5.0, "attenuation must be within 0..5 dB/cm/MHz");
  check(m_TGCCompensation >= 0.0 && m_TGCCompensation <= 1.5, "TGC compensation must be within 0..1.5");
  check(m_AxialPSFSigmaMM > 0.0 && m_LateralPSFSigmaMM > 0.0 && m_ElevationPSFSigmaMM > 0.0,
        "PSF sigmas must be positive");
  check(m_DynamicRangeDB >= 10.0 && m_DynamicRangeDB <= 120.0, "dynamic range must be within 10..120 dB");
  check(std::isfinite(m_SweepWobbleMM) && m_SweepWobbleMM >= 0.0 && m_SweepWobbleMM < 0.25 * m_LateralWidthMM,
        "sweep wobble must be within 0..width/4");

  // ---- The three scanned vertebrae and the field of view in CT space.
  const std::vector<int> levels = m_Generator->GetVertebraLabels();
  if (levels.empty())
  {
    itkExceptionMacro(<< "ultrasound acquisition: the phantom has no vertebra");
  }
  size_t centre = levels.size() / 2;
  if (m_CenterLevel != 0)
  {
    const auto it = std::find(levels.begin(), levels.end(), m_CenterLevel);
    if (it == levels.end())
    {
      itkExceptionMacro(<< "ultrasound acquisition: level " << m_CenterLevel << " is not in the phantom");
    }
    centre = static_cast<size_t>(it - levels.begin());
  }
  const size_t     first = centre > 0 ? centre - 1 : 0;
  const size_t     last = std::min(levels.size() - 1, centre + 1);
  Point<double, 3> lo, up;
  lo.Fill(1e300);
  up.Fill(-1e300);
  for (size_t l = first; l <= last; ++l)
  {
    Point<double, 3> a, b;
    m_Generator->GetVertebraBoundingBox(levels[l], a, b);
    for (unsigned d = 0; d < 3; ++d)
    {
      lo[d] = std::min(lo[d], a[d]);
      up[d] = std::max(up[d], b[d]);
    }
  }
  Point<double, 3> bodyLo, bodyUp;
  m_Generator->GetBodyBoundingBox(0.0, bodyLo, bodyUp);
  const double s = m_SpacingMM;
  const double sweepLength = (up[2] - lo[2]) + 16.0;
  const long   nLat = std::max(8L, static_cast<long>(std::lround(m_LateralWidthMM / s)));
  const long   nSweep = std::max(8L, static_cast<long>(std::lround(sweepLength / s)));
  const long   nDepth = std::max(8L, static_cast<long>(std::lround(m_DepthMM / s)));
  // Top centre of the field of view (CT space): just outside the skin of the back (+y posterior).
  Point<double, 3> topCT;
  topCT[0] = 0.5 * (lo[0] + up[0]);
  topCT[1] = bodyUp[1] + 1.0;
  topCT[2] = 0.5 * (lo[2] + up[2]);

  // ---- World geometry: CT directions seen through the inverse global pose, tilted.
  const auto             inv = spinereg::InvertRigid(m_Truth.Global);
  const Point<double, 3> topWorld = inv->TransformPoint(topCT);
  const auto             R = m_Truth.Global->GetMatrix(); // world -> CT rotation
  auto                   toWorld = [&](double x, double y, double z) {
    Vector<double, 3> v;
    for (unsigned i = 0; i < 3; ++i)
    {
      v[i] = R(0, i) * x + R(1, i) * y + R(2, i) * z; // R^T (x, y, z)
    }
    return v;
  };
  const double            tilt = m_BeamTiltDegrees * Math::pi / 180.0;
  const Vector<double, 3> lat0 = toWorld(1, 0, 0), sweep = toWorld(0, 0, 1), beam0 = toWorld(0, -1, 0);
  const Vector<double, 3> lat = lat0 * std::cos(tilt) + beam0 * std::sin(tilt);
  const Vector<double, 3> beam = beam0 * std::cos(tilt) - lat0 * std::sin(tilt);
  m_BeamDirection = beam;

  auto grid = OutputImageType::New();
  {
    OutputImageType::RegionType region;
    region.SetSize(
      { { static_cast<SizeValueType>(nLat), static_cast<SizeValueType>(nSweep), static_cast<SizeValueType>(nDepth) } });
    grid->SetRegions(region);
    OutputImageType::SpacingType sp;
    sp.Fill(s);
    grid->SetSpacing(sp);
    OutputImageType::DirectionType D;
    for (unsigned i = 0; i < 3; ++i)
    {
      D(i, 0) = lat[i];
      D(i, 1) = sweep[i];
      D(i, 2) = beam[i];
    }
    grid->SetDirection(D);
    Point<double, 3> origin = topWorld - lat * (0.5 * (nLat - 1) * s) - sweep * (0.5 * (nSweep - 1) * s);
    grid->SetOrigin(origin);
  }

  // ---- Anatomy at the true poses.
  m_TissueMap = m_Generator->GenerateTissueMap(grid, m_Truth);
  const unsigned char * tissue = m_TissueMap->GetBufferPointer();
  const long            n[3] = { nLat, nSweep, nDepth };
  const long            st[3] = { 1, nLat, nLat * nSweep };
  const SizeValueType   nv = static_cast<SizeValueType>(nLat) * nSweep * nDepth;
  auto                  mt = spinereg::MakeThreader(m_NumberOfWorkUnits);

  // First bone voxel of every scan line and how squarely the surface faces the beam.
  std::vector<long> hit(static_cast<size_t>(nLat * nSweep), -1);
  for (long line = 0; line < nLat * nSweep; ++line)
  {
    for (long k = 0; k < nDepth; ++k)
    {
      if (IsBone(tissue[line + k * st[2]]))
      {
        hit[line] = k;
        break;
      }
    }
  }
  std::vector<float> facing(hit.size(), 0.0f);
  for (long j = 0; j < nSweep; ++j)
  {
    for (long i = 0; i < nLat; ++i)
    {
      const long line = i + nLat * j;
      if (hit[line] < 0)
      {
        continue;
      }
      auto depthAt = [&](long ii, long jj) {
        ii = std::min(std::max(ii, 0L), nLat - 1);
        jj = std::min(std::max(jj, 0L), nSweep - 1);
        const long h = hit[ii + nLat * jj];
        return h < 0 ? static_cast<double>(hit[line]) + 3.0 : static_cast<double>(h); // a drop-off edge
      };
      const double gx = 0.5 * (depthAt(i + 1, j) - depthAt(i - 1, j));
      const double gy = 0.5 * (depthAt(i, j + 1) - depthAt(i, j - 1));
      const double c = 1.0 / std::sqrt(1.0 + gx * gx + gy * gy); // cos(normal, beam)
      facing[line] = static_cast<float>(c * c * c * c);
    }
  }

  // ---- Complex scatterer field with attenuation and imperfect TGC.
  const double         alphaNpPerMM = m_AttenuationDBPerCmMHz * m_FrequencyMHz / 8.686 / 10.0;
  std::vector<Complex> field(nv, Complex(0.0f, 0.0f));
  mt->ParallelizeArray(
    0,
    static_cast<SizeValueType>(nLat * nSweep),
    [&](SizeValueType lineU) {
      const long                            line = static_cast<long>(lineU);
      std::seed_seq                         seq{ m_Seed, 0x05u, static_cast<unsigned>(line) };
      std::mt19937                          rng(seq);
      std::normal_distribution<float>       g(0.0f, 1.0f);
      std::uniform_real_distribution<float> u(0.0f, 1.0f);
      const long                            hk = hit[line];
      unsigned char                         prev = tissue[line];
      for (long k = 0; k < nDepth; ++k)
      {
        const unsigned char t = tissue[line + k * st[2]];
        const double        depth = k * s;
        double              scale = 1.0;
        if (hk >= 0 && k > hk + 1)
        {
          scale = 0.02; // acoustic shadow: only a faint residual behind the bone
        }
        Complex v(0.0f, 0.0f);
        if (u(rng) < kDensity[t])
        {
          v += static_cast<float>(kEcho[t] * scale) * Complex(g(rng), g(rng));
        }
        if (k > 0 && t != prev && !IsBone(t) && !IsBone(prev) && (hk < 0 || k < hk))
        {
          const float ph = 2.0f * static_cast<float>(Math::pi) * u(rng);
          v += 0.8f * Complex(std::cos(ph), std::sin(ph)); // specular echo at a fascia
        }
        if (k == hk || k == hk + 1)
        {
          const float ph = 2.0f * static_cast<float>(Math::pi) * u(rng);
          const float a = (k == hk ? 9.0f : 3.0f) * (0.15f + 0.85f * facing[line]);
          v += a * Complex(std::cos(ph), std::sin(ph));
        }
        const double gain = std::exp(-2.0 * alphaNpPerMM * depth) *
                            std::exp(2.0 * alphaNpPerMM * m_TGCCompensation * depth) *
                            (1.0 + 0.15 * std::sin(2.0 * Math::pi * depth / 25.0));
        field[line + k * st[2]] = v * static_cast<float>(gain);
        prev = t;
      }
    },
    nullptr);

  // ---- Anisotropic PSF (axial carrier at the centre frequency), then the envelope.
  const double wavelengthMM = 1.54 / m_FrequencyMHz;
  ConvolveAxis(field, n, 2, GaussianKernel(m_AxialPSFSigmaMM / s, s / wavelengthMM), mt);
  ConvolveAxis(field, n, 0, GaussianKernel(m_LateralPSFSigmaMM / s, 0.0), mt);
  ConvolveAxis(field, n, 1, GaussianKernel(m_ElevationPSFSigmaMM / s, 0.0), mt);

  std::vector<float> envelope(nv);
  mt->ParallelizeArray(
    0,
    static_cast<SizeValueType>(nDepth),
    [&](SizeValueType k) {
      std::seed_seq                   seq{ m_Seed, 0x0Eu, static_cast<unsigned>(k) };
      std::mt19937                    rng(seq);
      std::normal_distribution<float> g(0.0f, 0.004f); // electronic noise
      for (long p = 0; p < nLat * nSweep; ++p)
      {
        const SizeValueType v = p + static_cast<SizeValueType>(k) * st[2];
        envelope[v] = std::abs(field[v] + Complex(g(rng), g(rng)));
      }
    },
    nullptr);

  // ---- Freehand field of view: the probe's lateral position wobbles along the sweep.
  std::mt19937                           frng(m_Seed * 7919u + 3u);
  std::uniform_real_distribution<double> phase(0.0, 2.0 * Math::pi);
  const double                           ph1 = phase(frng), ph2 = phase(frng);
  std::vector<long>                      latLo(nSweep), latHi(nSweep);
  const double                           halfWidth = 0.5 * (nLat - 1) * s - m_SweepWobbleMM;
  for (long j = 0; j < nSweep; ++j)
  {
    const double y = j * s;
    const double c = m_SweepWobbleMM * (0.7 * std::sin(2.0 * Math::pi * y / 70.0 + ph1) +
                                        0.3 * std::sin(2.0 * Math::pi * y / 23.0 + ph2));
    const double mid = 0.5 * (nLat - 1);
    latLo[j] = std::max(0L, static_cast<long>(std::ceil(mid + (c - halfWidth) / s)));
    latHi[j] = std::min(nLat - 1, static_cast<long>(std::floor(mid + (c + halfWidth) / s)));
  }

  // ---- Log compression to 8 bits; the reference level is a high percentile of the envelope.
  std::vector<float> sample;
  sample.reserve(nv / 7 + 1);
  for (SizeValueType v = 0; v < nv; v += 7)
  {
    sample.push_back(envelope[v]);
  }
  const size_t q = static_cast<size_t>(0.995 * (sample.size() - 1));
  std::nth_element(sample.begin(), sample.begin() + q, sample.end());
  const double ref = std::max(1e-6, static_cast<double>(sample[q]));
  m_Output = OutputImageType::New();
  m_Output->CopyInformation(grid);
  m_Output->SetRegions(grid->GetLargestPossibleRegion());
  m_Output->Allocate();
  unsigned char * out = m_Output->GetBufferPointer();
  const double    dr = m_DynamicRangeDB;
  for (long k = 0; k < nDepth; ++k)
  {
    for (long j = 0; j < nSweep; ++j)
    {
      for (long i = 0; i < nLat; ++i)
      {
        const SizeValueType v = i + nLat * (j + nSweep * k);
        if (i < latLo[j] || i > latHi[j] || tissue[v] == static_cast<unsigned char>(Tissue::Air))
        {
          out[v] = 0;
          continue;
        }
        const double db = 20.0 * std::log10(std::max(1e-12, static_cast<double>(envelope[v])) / ref);
        const double val = 255.0 * (1.0 + db / dr);
        out[v] = static_cast<unsigned char>(std::lround(std::min(255.0, std::max(1.0, val))));
      }
    }
  }
}

void
UltrasoundAcquisitionSimulator::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "SpacingMM: " << m_SpacingMM << std::endl;
  os << indent << "CenterLevel: " << m_CenterLevel << std::endl;
  os << indent << "LateralWidthMM: " << m_LateralWidthMM << std::endl;
  os << indent << "DepthMM: " << m_DepthMM << std::endl;
  os << indent << "BeamTiltDegrees: " << m_BeamTiltDegrees << std::endl;
  os << indent << "FrequencyMHz: " << m_FrequencyMHz << std::endl;
  os << indent << "AttenuationDBPerCmMHz: " << m_AttenuationDBPerCmMHz << std::endl;
  os << indent << "TGCCompensation: " << m_TGCCompensation << std::endl;
  os << indent << "PSF sigmas (mm): " << m_AxialPSFSigmaMM << ", " << m_LateralPSFSigmaMM << ", "
     << m_ElevationPSFSigmaMM << std::endl;
  os << indent << "DynamicRangeDB: " << m_DynamicRangeDB << std::endl;
  os << indent << "SweepWobbleMM: " << m_SweepWobbleMM << std::endl;
  os << indent << "Seed: " << m_Seed << std::endl;
}

namespace spinereg
{
void
WriteUltrasoundCase(const std::string &           dir,
                    const SpinePhantomGenerator * generator,
                    const CaseTruth &             truth,
                    bool                          smallPreset,
                    const UltrasoundCaseOptions & options)
{
  if (!generator)
  {
    itkGenericExceptionMacro(<< "ultrasound case: no phantom generator");
  }
  auto        sim = UltrasoundAcquisitionSimulator::New();
  std::string preset = options.Preset.empty() ? (smallPreset ? "small" : "full") : options.Preset;
  if (preset != "small" && preset != "full")
  {
    itkGenericExceptionMacro(<< "ultrasound case: unknown preset \"" << preset << "\" (full or small)");
  }
  sim->SetPreset(preset == "small" ? UltrasoundAcquisitionSimulator::SizePreset::Small
                                   : UltrasoundAcquisitionSimulator::SizePreset::Full);
  if (options.SpacingMM > 0.0)
  {
    sim->SetSpacingMM(options.SpacingMM);
  }
  sim->SetGenerator(generator);
  sim->SetTruth(truth);
  sim->SetSeed(options.Seed > 0 ? options.Seed : 1u);
  sim->SetNumberOfWorkUnits(options.NumberOfWorkUnits);
  sim->Update();
  MakeDirectories(dir);
  const auto &   b = sim->GetBeamDirection();
  nlohmann::json j;
  j["beam_direction"] = { b[0], b[1], b[2] };
  j["spacing_mm"] = sim->GetSpacingMM();
  const auto size = sim->GetOutput()->GetLargestPossibleRegion().GetSize();
  j["size"] = { size[0], size[1], size[2] };
  j["field_of_view"] = "voxels with value 0 lie outside the field of view";
  j["probe"] = "linear";
  j["generator"] = "SpineReg UltrasoundAcquisitionSimulator (scatterers, anisotropic PSF, specular bone, shadows, "
                   "attenuation with imperfect TGC, 8-bit log compression)";
  j["seed"] = sim->GetSeed();
  const std::string usFile = dir + "/us.nii.gz";
  WriteImageAtomic(sim->GetOutput(), usFile);
  try
  {
    WriteTextFileAtomic(dir + "/us.json", j.dump(2) + "\n");
  }
  catch (...)
  {
    std::remove(usFile.c_str());
    throw;
  }
}

void
WriteUltrasoundCase(const std::string &           dir,
                    const PhantomCaseOptions &    caseOptions,
                    const UltrasoundCaseOptions & options)
{
  const CaseTruth truth = ReadCaseTruth(dir + "/truth.json");
  const bool      small = caseOptions.Preset == "small";
  if (!small && caseOptions.Preset != "full")
  {
    itkGenericExceptionMacro(<< "ultrasound case: unknown phantom preset \"" << caseOptions.Preset << "\"");
  }
  auto gen = SpinePhantomGenerator::New();
  gen->SetPreset(small ? SpinePhantomGenerator::SizePreset::Small : SpinePhantomGenerator::SizePreset::Full);
  gen->SetLevels(caseOptions.Levels);
  gen->SetCurvatureDegrees(caseOptions.CurvatureDegrees);
  gen->SetNoiseSigmaHU(caseOptions.NoiseSigmaHU);
  gen->SetSeed(caseOptions.Seed);
  gen->SetNumberOfWorkUnits(caseOptions.NumberOfWorkUnits);
  UltrasoundCaseOptions o = options;
  if (o.Seed == 0)
  {
    o.Seed = caseOptions.Seed;
  }
  if (o.NumberOfWorkUnits == 0)
  {
    o.NumberOfWorkUnits = caseOptions.NumberOfWorkUnits;
  }
  WriteUltrasoundCase(dir, gen, truth, small, o);
}
} // namespace spinereg
} // namespace itk
