/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// DRR benchmark: renders one AP view of a synthetic body CT with our
// DRRImageFilter (Siddon and trilinear) and with ITK's
// RayCastInterpolateImageFunction through ResampleImageFilter, prints times
// (best of N) and agreement, and writes the CT and the DRRs so that
// run_drr_benchmark.sh can run `plastimatch drr` on the same geometry and
// compare (the --compare-plastimatch mode of this program).
//
// Matched model: plastimatch's drr (HU conversion "preprocess") uses
// mu = 0.022 (1 + HU/1000) /mm for HU > -800 and 0 otherwise, and writes the
// line integral divided by 10 (mm -> cm). Our "matched" renders use
// MuWater = 0.022 and Threshold = -800 HU, and the comparison multiplies
// plastimatch's output by 10. The CT never holds exactly -800 HU.
#include "itkDRRImageFilter.h"
#include "itkHUToAttenuationImageFilter.h"
#include "itkSpineRegTypes.h"
#include "itkXRayViewGeometry.h"

#include "itkImageFileReader.h"
#include "itkCastImageFilter.h"
#include "itkImageFileWriter.h"
#include "itkMultiThreaderBase.h"
#include "itkRayCastInterpolateImageFunction.h"
#include "itkResampleImageFilter.h"
#include "itkTranslationTransform.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <random>
#include <sstream>
#include <sys/resource.h>
#include <string>
#include <vector>

namespace
{
using CTImageType = itk::spinereg::CTImageType;
using ProjectionImageType = itk::spinereg::ProjectionImageType;
using FilterType = itk::DRRImageFilter<CTImageType>;
using MethodEnum = itk::DRRImageFilterEnums::Method;

struct Options
{
  unsigned              nx{ 512 }, ny{ 512 }, nz{ 256 };
  double                sx{ 0.8 }, sy{ 0.8 }, sz{ 1.25 };
  unsigned              det{ 512 };
  double                pixel{ 0.0 }; // 0: chosen so the body's width fills ~90 % of the detector
  double                sad{ 1000.0 }, sid{ 1500.0 };
  unsigned              repeat{ 3 };
  unsigned              threads{ 0 };
  bool                  itk{ true };
  bool                  writeCT{ true };
  bool                  trilinear{ true };
  bool                  fractionalHU{ false }; // float HU with fractions (written as float) instead of integers
  std::string           out{ "." };
  std::string           comparePlastimatch;
  unsigned              views{ 20 }; // view files for the many-views run of run_drr_benchmark.sh
  std::vector<unsigned> scaling;     // detector sizes of the ray-casting scaling run
};

double
now()
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/** A body-like CT in HU: air (with noise) around an elliptical body of fat and
 * soft tissue, a lumbar-spine-like column of vertebrae (cortical shell,
 * cancellous core, posterior elements) separated by discs, and two iliac
 * bone plates. Deterministic (seeded). Values are never exactly -800 HU.
 * Integer HU (as a scanner stores them; written as 16-bit) unless
 * o.fractionalHU, which keeps the noise's fractions (written as float). */
CTImageType::Pointer
makeBodyCT(const Options & o)
{
  auto                  ct = CTImageType::New();
  CTImageType::SizeType size = { { o.nx, o.ny, o.nz } };
  ct->SetRegions(size);
  CTImageType::SpacingType sp;
  sp[0] = o.sx;
  sp[1] = o.sy;
  sp[2] = o.sz;
  ct->SetSpacing(sp);
  CTImageType::PointType origin;
  origin[0] = -0.5 * (o.nx - 1) * o.sx;
  origin[1] = -0.5 * (o.ny - 1) * o.sy;
  origin[2] = -0.5 * (o.nz - 1) * o.sz;
  ct->SetOrigin(origin);
  ct->Allocate();
  const double W = o.nx * o.sx, H = o.ny * o.sy, L = o.nz * o.sz;
  const double a = 0.42 * W, b = 0.30 * H;         // body semi-axes (x, y)
  const double fat = 0.04 * W;                     // subcutaneous fat thickness
  const double vy = 0.35 * b, vr = 0.09 * W * 0.5; // vertebral body centre (posterior, +y) and radius
  const double period = std::max(0.14 * L, 4.0 * o.sz), disc = 0.25 * period;
  float *      p = ct->GetBufferPointer();
  itk::MultiThreaderBase::New()->ParallelizeArray(
    0,
    o.nz,
    [&](itk::SizeValueType z) {
      std::mt19937                    rng(12345u + static_cast<unsigned>(z));
      std::normal_distribution<float> noise(0.0f, 12.0f);
      const double                    wz = origin[2] + z * o.sz;
      const double                    phase = std::fmod(wz - origin[2], period);
      const bool                      inDisc = phase < disc;
      for (unsigned y = 0; y < o.ny; ++y)
      {
        const double wy = origin[1] + y * o.sy;
        for (unsigned x = 0; x < o.nx; ++x)
        {
          const double wx = origin[0] + x * o.sx;
          double       hu = -1000.0;
          const double e = (wx * wx) / (a * a) + (wy * wy) / (b * b);
          if (e <= 1.0)
          {
            const double inner = (wx * wx) / ((a - fat) * (a - fat)) + (wy * wy) / ((b - fat) * (b - fat));
            hu = inner <= 1.0 ? 40.0 : -100.0;
            // vertebral body
            const double r = std::sqrt(wx * wx + (wy - vy) * (wy - vy));
            if (r < vr)
            {
              hu = inDisc ? 90.0 : (r > vr - 2.5 ? 1100.0 : 260.0);
            }
            // posterior elements: spinous process and laminae
            if (!inDisc && std::abs(wx) < 0.12 * vr * 2 && wy > vy + vr + 4 && wy < vy + vr + 0.9 * vr + 25)
            {
              hu = 700.0;
            }
            if (!inDisc && std::abs(wy - (vy + vr + 3)) < 3.0 && std::abs(wx) < 1.3 * vr)
            {
              hu = 800.0;
            }
            // iliac plates in the lower third
            if (wz < origin[2] + 0.33 * L && std::abs(std::abs(wx) - 0.55 * a) < 4.0 && std::abs(wy) < 0.6 * b)
            {
              hu = 900.0;
            }
          }
          float v = static_cast<float>(hu) + noise(rng);
          if (!o.fractionalHU)
          {
            v = std::round(v);
          }
          if (v == -800.0f)
          {
            v = o.fractionalHU ? -800.5f : -801.0f;
          }
          p[(static_cast<size_t>(z) * o.ny + y) * o.nx + x] = v;
        }
      }
    },
    nullptr);
  return ct;
}

itk::XRayViewGeometry
makeView(const Options & o, double pixel, double gantryDegrees = 0.0)
{
  // plastimatch: nrm = (0,-1,0) (source anterior), vup = (0,0,1), isocentre 0.
  // Its camera is iso + sad * nrm, the panel centre cam - sid * nrm, columns
  // along nrm x vup negated = +x, rows along -vup = -z: exactly FromCArm at
  // gantry angle 0 (u = +x, v = -z) with the centred principal point.
  itk::XRayViewGeometry::CArmParameters c;
  c.SourceToIsocenterDistance = o.sad;
  c.SourceToDetectorDistance = o.sid;
  c.GantryAngleDegrees = gantryDegrees;
  c.Isocenter.Fill(0.0);
  c.DetectorSize = { { o.det, o.det } };
  c.DetectorSpacing.Fill(pixel);
  return itk::XRayViewGeometry::FromCArm(c);
}

/** Process CPU time (user + system, all threads), seconds. */
double
cpuNow()
{
  rusage u;
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

struct Stats
{
  double maxAbs{ 0 }, meanAbs{ 0 }, range{ 0 };
};

/** Differences of a against the reference b, relative to b's range. */
Stats
compare(const float * a, const float * b, size_t n)
{
  Stats  s;
  double lo = b[0], hi = b[0], sum = 0.0;
  for (size_t k = 0; k < n; ++k)
  {
    lo = std::min<double>(lo, b[k]);
    hi = std::max<double>(hi, b[k]);
    const double d = std::abs(static_cast<double>(a[k]) - b[k]);
    s.maxAbs = std::max(s.maxAbs, d);
    sum += d;
  }
  s.meanAbs = sum / n;
  s.range = hi - lo;
  return s;
}

void
printStats(const std::string & what, const Stats & s)
{
  std::cout << std::left << std::setw(44) << what << " max |diff| " << std::setw(10) << s.maxAbs << " ("
            << std::setprecision(3) << 100.0 * s.maxAbs / s.range << " % of range)  mean |diff| " << std::setw(10)
            << std::setprecision(4) << s.meanAbs << " (" << std::setprecision(3) << 100.0 * s.meanAbs / s.range
            << " %)  range " << std::setprecision(5) << s.range << std::endl;
}

template <typename TImage>
void
write(const TImage * image, const std::string & name)
{
  auto w = itk::ImageFileWriter<TImage>::New();
  w->SetInput(image);
  w->SetFileName(name);
  w->Update();
}

struct Timing
{
  double cold{ 0 }, best{ 1e300 };
  double coldCpu{ 0 }, bestCpu{ 1e300 }; // CPU seconds, robust to a loaded machine
};

Timing
timeRender(const CTImageType *            ct,
           const itk::XRayViewGeometry &  view,
           MethodEnum                     method,
           double                         muWater,
           bool                           threshold,
           unsigned                       repeat,
           ProjectionImageType::Pointer & result,
           double *                       emptyFraction = nullptr)
{
  Timing t;
  auto   f = FilterType::New();
  f->SetInput(ct);
  f->SetView(view);
  f->SetMethod(method);
  f->SetMuWater(muWater);
  if (threshold)
  {
    f->SetThreshold(-800.0);
  }
  double t0 = now(), c0 = cpuNow();
  f->Update(); // includes the attenuation cache (HU -> mu, block grid)
  t.cold = now() - t0;
  t.coldCpu = cpuNow() - c0;
  for (unsigned r = 0; r < repeat; ++r)
  {
    f->Modified(); // re-render; the cache stays (same input)
    t0 = now();
    c0 = cpuNow();
    f->Update();
    t.best = std::min(t.best, now() - t0);
    t.bestCpu = std::min(t.bestCpu, cpuNow() - c0);
  }
  if (emptyFraction)
  {
    *emptyFraction = f->GetEmptyBlockFraction();
  }
  result = f->GetOutput();
  result->DisconnectPipeline();
  return t;
}

int
comparePlastimatch(const Options & o)
{
  auto reader = itk::ImageFileReader<ProjectionImageType>::New();
  reader->SetFileName(o.out + "/ours_siddon_matched.mha");
  reader->Update();
  ProjectionImageType::Pointer ours = reader->GetOutput();
  const unsigned               n = ours->GetLargestPossibleRegion().GetSize()[0];
  const size_t                 np = static_cast<size_t>(n) * n;
  std::ifstream                in(o.comparePlastimatch, std::ios::binary);
  if (!in)
  {
    std::cerr << "cannot read " << o.comparePlastimatch << std::endl;
    return EXIT_FAILURE;
  }
  std::vector<float> pl(np);
  in.read(reinterpret_cast<char *>(pl.data()), np * sizeof(float));
  if (static_cast<size_t>(in.gcount()) != np * sizeof(float))
  {
    std::cerr << o.comparePlastimatch << " holds fewer than " << np << " floats" << std::endl;
    return EXIT_FAILURE;
  }
  for (float & v : pl)
  {
    v *= 10.0f; // plastimatch divides the line integral by 10 (mm -> cm)
  }
  // plastimatch writes rows (along -vup) of columns (along nrm x vup negated);
  // we check that this identity layout is the best of the 8 flips/transposes,
  // which validates the geometry matching rather than assuming it.
  int                bestK = -1;
  double             bestMean = 1e300;
  Stats              bestStats;
  std::vector<float> t(np);
  const char *       names[8] = { "identity",  "flip-cols",           "flip-rows",           "rot180",
                                  "transpose", "transpose+flip-cols", "transpose+flip-rows", "anti-transpose" };
  for (int k = 0; k < 8; ++k)
  {
    for (unsigned r = 0; r < n; ++r)
      for (unsigned c = 0; c < n; ++c)
      {
        unsigned rr = r, cc = c;
        if (k & 4)
          std::swap(rr, cc);
        if (k & 1)
          cc = n - 1 - cc;
        if (k & 2)
          rr = n - 1 - rr;
        t[static_cast<size_t>(r) * n + c] = pl[static_cast<size_t>(rr) * n + cc];
      }
    const Stats s = compare(ours->GetBufferPointer(), t.data(), np);
    if (s.meanAbs < bestMean)
    {
      bestMean = s.meanAbs;
      bestK = k;
      bestStats = s;
    }
  }
  std::cout << "plastimatch layout that matches ours best: " << names[bestK]
            << (bestK == 0 ? " (as derived from plastimatch's geometry)" : " (NOT the derived layout!)") << std::endl;
  printStats("ours Siddon (matched) vs plastimatch exact:", bestStats);
  // Same for the trilinear render.
  reader = itk::ImageFileReader<ProjectionImageType>::New();
  reader->SetFileName(o.out + "/ours_trilinear_matched.mha");
  reader->Update();
  if (bestK == 0)
  {
    printStats("ours trilinear (matched) vs plastimatch exact:",
               compare(reader->GetOutput()->GetBufferPointer(), pl.data(), np));
  }
  const bool ok = bestK == 0 && bestStats.maxAbs <= 0.01 * bestStats.range;
  std::cout << "agreement target (max |diff| <= 1 % of range): " << (ok ? "MET" : "NOT MET") << std::endl;
  return EXIT_SUCCESS;
}
} // namespace

int
main(int argc, char * argv[])
{
  Options o;
  for (int i = 1; i < argc; ++i)
  {
    const std::string a = argv[i];
    auto              need = [&](int k) {
      if (i + k >= argc)
      {
        std::cerr << a << " needs " << k << " value(s)" << std::endl;
        std::exit(2);
      }
    };
    if (a == "--size")
    {
      need(3);
      o.nx = std::atoi(argv[++i]);
      o.ny = std::atoi(argv[++i]);
      o.nz = std::atoi(argv[++i]);
    }
    else if (a == "--spacing")
    {
      need(3);
      o.sx = std::atof(argv[++i]);
      o.sy = std::atof(argv[++i]);
      o.sz = std::atof(argv[++i]);
    }
    else if (a == "--det")
    {
      need(1);
      o.det = std::atoi(argv[++i]);
    }
    else if (a == "--pixel")
    {
      need(1);
      o.pixel = std::atof(argv[++i]);
    }
    else if (a == "--repeat")
    {
      need(1);
      o.repeat = std::atoi(argv[++i]);
    }
    else if (a == "--threads")
    {
      need(1);
      o.threads = std::atoi(argv[++i]);
    }
    else if (a == "--out")
    {
      need(1);
      o.out = argv[++i];
    }
    else if (a == "--views")
    {
      need(1);
      o.views = std::atoi(argv[++i]);
    }
    else if (a == "--scaling")
    {
      need(1);
      std::istringstream list(argv[++i]);
      for (std::string n; std::getline(list, n, ',');)
      {
        o.scaling.push_back(std::atoi(n.c_str()));
      }
    }
    else if (a == "--no-itk")
    {
      o.itk = false;
    }
    else if (a == "--no-trilinear")
    {
      o.trilinear = false;
    }
    else if (a == "--fractional-hu")
    {
      o.fractionalHU = true;
    }
    else if (a == "--no-ct")
    {
      o.writeCT = false;
    }
    else if (a == "--compare-plastimatch")
    {
      need(1);
      o.comparePlastimatch = argv[++i];
    }
    else
    {
      std::cerr
        << "usage: " << argv[0]
        << " [--size NX NY NZ] [--spacing SX SY SZ] [--det N] [--pixel MM] [--repeat R] [--threads T]"
           " [--out DIR] [--views N] [--scaling N1,N2,...] [--no-itk] [--no-ct] [--no-trilinear] [--fractional-hu]"
           " [--compare-plastimatch FILE.raw]"
        << std::endl;
      return 2;
    }
  }
  if (o.nx < 4 || o.ny < 4 || o.nz < 4 || o.det < 4 || o.repeat < 1 ||
      std::any_of(o.scaling.begin(), o.scaling.end(), [](unsigned n) { return n < 4; }))
  {
    std::cerr << "sizes must be at least 4 and repeat at least 1" << std::endl;
    return 2;
  }
  try
  {
    if (o.threads > 0)
    {
      itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(o.threads);
    }
    if (!o.comparePlastimatch.empty())
    {
      return comparePlastimatch(o);
    }
    const double pixel = o.pixel > 0 ? o.pixel : 0.9 * (o.nx * o.sx) * (o.sid / o.sad) / o.det;
    std::cout << "CT " << o.nx << " x " << o.ny << " x " << o.nz << " voxels of " << o.sx << " x " << o.sy << " x "
              << o.sz << " mm; detector " << o.det << " x " << o.det << " pixels of " << pixel << " mm; SAD " << o.sad
              << " mm, SID " << o.sid << " mm; " << itk::MultiThreaderBase::GetGlobalDefaultNumberOfThreads()
              << " threads" << std::endl;
    double t0 = now();
    auto   ct = makeBodyCT(o);
    std::cout << "phantom built in " << now() - t0 << " s" << std::endl;
    const itk::XRayViewGeometry view = makeView(o, pixel);

    // Geometry for plastimatch (read by run_drr_benchmark.sh).
    {
      std::ofstream g(o.out + "/plastimatch_geometry.sh");
      g << std::setprecision(17);
      g << "PLM_SAD=" << o.sad << "\nPLM_SID=" << o.sid << "\nPLM_RES=\"" << o.det << " " << o.det << "\"\n"
        << "PLM_SIZE=\"" << pixel * o.det << " " << pixel * o.det << "\"\n"
        << "PLM_CENTER=\"" << 0.5 * (o.det - 1) << " " << 0.5 * (o.det - 1) << "\"\n"
        << "PLM_NRM=\"0 -1 0\"\nPLM_VUP=\"0 0 1\"\nPLM_ISO=\"0 0 0\"\n";
    }
    if (o.writeCT)
    {
      t0 = now();
      if (o.fractionalHU)
      {
        write(ct.GetPointer(), o.out + "/ct.mha");
      }
      else
      {
        auto cast = itk::CastImageFilter<CTImageType, itk::Image<short, 3>>::New();
        cast->SetInput(ct);
        cast->Update();
        write(cast->GetOutput(), o.out + "/ct.mha");
      }
      std::cout << "CT written in " << now() - t0 << " s" << std::endl;
    }

    ProjectionImageType::Pointer sidM, triM, sidD, triD;
    double                       emptyM = 0, emptyD = 0;
    const Timing                 tSidM = timeRender(ct, view, MethodEnum::Siddon, 0.022, true, o.repeat, sidM, &emptyM);
    const Timing                 tTriM =
      o.trilinear ? timeRender(ct, view, MethodEnum::Trilinear, 0.022, true, o.repeat, triM) : Timing{};
    const Timing tSidD = timeRender(ct, view, MethodEnum::Siddon, 0.02, false, o.repeat, sidD, &emptyD);
    const Timing tTriD =
      o.trilinear ? timeRender(ct, view, MethodEnum::Trilinear, 0.02, false, o.repeat, triD) : Timing{};
    if (!o.trilinear)
    {
      triM = sidM; // placeholders so that the outputs below exist
      triD = sidD;
    }
    write(sidM.GetPointer(), o.out + "/ours_siddon_matched.mha");
    write(triM.GetPointer(), o.out + "/ours_trilinear_matched.mha");
    write(sidD.GetPointer(), o.out + "/ours_siddon_default.mha");

    std::cout << std::fixed << std::setprecision(4);
    std::cout << "ours Siddon    (mu_w 0.022, threshold -800 HU): first " << tSidM.cold
              << " s (with HU->mu cache), best of " << o.repeat << " " << tSidM.best << " s; empty blocks "
              << 100 * emptyM << " %" << std::endl;
    std::cout << "   CPU time (all threads): Siddon first " << tSidM.coldCpu << " s, best " << tSidM.bestCpu << " s";
    if (o.trilinear)
    {
      std::cout << "; trilinear first " << tTriM.coldCpu << " s, best " << tTriM.bestCpu << " s";
    }
    std::cout << std::endl;
    if (o.trilinear)
    {
      std::cout << "ours trilinear (mu_w 0.022, threshold -800 HU): first " << tTriM.cold << " s, best " << tTriM.best
                << " s (step " << 0.5 * std::min({ o.sx, o.sy, o.sz }) << " mm)" << std::endl;
    }
    std::cout << "ours Siddon    (mu_w 0.02, no threshold)      : first " << tSidD.cold << " s, best " << tSidD.best
              << " s; empty blocks " << 100 * emptyD << " % (noisy air is not empty)" << std::endl;
    if (o.trilinear)
    {
      std::cout << "ours trilinear (mu_w 0.02, no threshold)      : first " << tTriD.cold << " s, best " << tTriD.best
                << " s" << std::endl;
    }
    std::cout << std::defaultfloat;
    const size_t np = static_cast<size_t>(o.det) * o.det;
    printStats("ours trilinear vs ours Siddon (matched):",
               compare(triM->GetBufferPointer(), sidM->GetBufferPointer(), np));

    if (o.itk)
    {
      // ITK's ray caster on the same attenuation volume (it ignores the CT
      // direction; ours is the identity here). The output is a 3D image of
      // N x N x 1 lying on the detector plane.
      using HUFilter = itk::HUToAttenuationImageFilter<CTImageType>;
      auto toMu = HUFilter::New();
      toMu->SetInput(ct);
      toMu->SetMuWater(0.022);
      toMu->Update();
      CTImageType::Pointer mu = toMu->GetOutput();
      mu->DisconnectPipeline();
      {
        float *       m = mu->GetBufferPointer();
        const float * h = ct->GetBufferPointer();
        const size_t  nv = mu->GetBufferedRegion().GetNumberOfPixels();
        for (size_t k = 0; k < nv; ++k)
        {
          if (h[k] < -800.0f)
          {
            m[k] = 0.0f; // plastimatch's cut-off, as our Threshold applies it
          }
        }
      }
      using Interp = itk::RayCastInterpolateImageFunction<CTImageType, double>;
      auto interp = Interp::New();
      interp->SetInputImage(mu);
      interp->SetFocalPoint(view.GetSource());
      interp->SetTransform(itk::TranslationTransform<double, 3>::New());
      interp->SetThreshold(0.0);
      using Resample = itk::ResampleImageFilter<CTImageType, CTImageType>;
      auto resample = Resample::New();
      resample->SetInput(mu);
      resample->SetInterpolator(interp);
      resample->SetTransform(itk::TranslationTransform<double, 3>::New());
      CTImageType::SizeType size = { { o.det, o.det, 1 } };
      resample->SetSize(size);
      CTImageType::SpacingType sp;
      sp[0] = pixel;
      sp[1] = pixel;
      sp[2] = 1.0;
      resample->SetOutputSpacing(sp);
      resample->SetOutputOrigin(view.GetDetectorOrigin());
      CTImageType::DirectionType d;
      const auto                 nrm = view.GetDetectorNormal();
      for (unsigned r = 0; r < 3; ++r)
      {
        d(r, 0) = view.GetDetectorU()[r];
        d(r, 1) = view.GetDetectorV()[r];
        d(r, 2) = nrm[r];
      }
      resample->SetOutputDirection(d);
      resample->SetDefaultPixelValue(0.0);
      t0 = now();
      resample->Update();
      const double tItk = now() - t0;
      std::cout << std::fixed << std::setprecision(4)
                << "ITK RayCastInterpolateImageFunction + ResampleImageFilter: " << tItk << " s (one run)"
                << std::defaultfloat << std::endl;
      printStats("ITK ray cast vs ours trilinear (matched):",
                 compare(resample->GetOutput()->GetBufferPointer(), triM->GetBufferPointer(), np));
      printStats("ITK ray cast vs ours Siddon (matched):",
                 compare(resample->GetOutput()->GetBufferPointer(), sidM->GetBufferPointer(), np));
      std::cout << std::fixed << std::setprecision(2)
                << "speed-up ours Siddon (cached) vs ITK ray cast: " << tItk / tSidM.best
                << "x; first render: " << tItk / tSidM.cold << "x" << std::defaultfloat << std::endl;
    }
    // View files for `spinereg drr` as a whole process (run_drr_benchmark.sh):
    // the matched AP view, and o.views views around the gantry (360 / views
    // degrees apart, as `plastimatch drr -a N -N 360/N`).
    view.WriteJSON(o.out + "/view.json");
    for (unsigned k = 0; k < o.views; ++k)
    {
      std::ostringstream name;
      name << o.out << "/view_" << std::setw(2) << std::setfill('0') << k << ".json";
      makeView(o, pixel, 360.0 * k / o.views).WriteJSON(name.str());
    }
    // Ray casting alone against the detector size: the same physical detector
    // sampled with N x N pixels, the attenuation cache built once.
    std::ostringstream scaling;
    if (!o.scaling.empty())
    {
      auto f = FilterType::New();
      f->SetInput(ct);
      f->SetMuWater(0.022);
      f->SetThreshold(-800.0);
      std::cout << std::fixed << std::setprecision(4);
      for (const unsigned n : o.scaling)
      {
        Options on = o;
        on.det = n;
        f->SetView(makeView(on, pixel * o.det / n));
        f->Update(); // the first one builds the cache
        double best = 1e300;
        for (unsigned r = 0; r < o.repeat; ++r)
        {
          f->Modified();
          const double t = now();
          f->Update();
          best = std::min(best, now() - t);
        }
        std::cout << "ours Siddon ray casting " << n << " x " << n << ": best " << best << " s, "
                  << 1e9 * best / (static_cast<double>(n) * n) << " ns per ray" << std::endl;
        scaling << n << ":" << best << " ";
      }
      std::cout << std::defaultfloat;
    }
    std::ofstream(o.out + "/ours_times.sh")
      << std::setprecision(6) << "OURS_SIDDON_BEST=" << tSidM.best << "\nOURS_SIDDON_FIRST=" << tSidM.cold
      << "\nOURS_TRILINEAR_BEST=" << tTriM.best << "\nOURS_TRILINEAR_FIRST=" << tTriM.cold
      << "\nOURS_SIDDON_BEST_CPU=" << tSidM.bestCpu << "\nOURS_SIDDON_FIRST_CPU=" << tSidM.coldCpu
      << "\nOURS_TRILINEAR_BEST_CPU=" << tTriM.bestCpu << "\nOURS_SCALING=\"" << scaling.str() << "\"\n"
      << "OURS_VIEWS=" << o.views << "\n";
  }
  catch (const itk::ExceptionObject & e)
  {
    std::cerr << "error: " << e.GetDescription() << std::endl;
    return EXIT_FAILURE;
  }
  return EXIT_SUCCESS;
}
