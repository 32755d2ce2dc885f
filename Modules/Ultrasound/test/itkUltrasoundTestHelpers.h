/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkUltrasoundTestHelpers_h
#define itkUltrasoundTestHelpers_h

// The synthetic slabs, spine scene and ultrasound images shared by the
// Ultrasound module's tests.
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

#include <array>
#include <algorithm>
#include <cmath>
#include <random>

namespace ultrasound_test
{
using itk::spinereg::CTImageType;
using itk::spinereg::UltrasoundImageType;
using VectorType = itk::Vector<double, 3>;
using PointType = itk::Point<double, 3>;

inline VectorType
Vec(double x, double y, double z)
{
  VectorType v;
  v[0] = x;
  v[1] = y;
  v[2] = z;
  return v;
}

template <typename TImage>
inline typename TImage::Pointer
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
inline CTImageType::Pointer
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

inline itk::UltrasoundSimulationFilter::Pointer
Simulate(const CTImageType * ct, const itk::ImageBase<3> * grid, const VectorType & beam)
{
  auto f = itk::UltrasoundSimulationFilter::New();
  f->SetInput(ct);
  f->SetReferenceImage(grid);
  f->SetBeamDirection(beam);
  f->Update();
  return f;
}

inline float
At(itk::Image<float, 3> * img, long i, long j, long k)
{
  return img->GetPixel({ { i, j, k } });
}
inline unsigned
At(itk::Image<unsigned char, 3> * img, long i, long j, long k)
{
  return img->GetPixel({ { i, j, k } });
}

inline double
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

inline SpineScene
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
inline UltrasoundImageType::Pointer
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

/** U = a p + b R + g (normal), psi (occluded), uMax (bone) built from the simulation itself. */
inline UltrasoundImageType::Pointer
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

/** ExactUltrasound with the constants most tests use: a 0.04, b 90, g 110, psi 12, bone 400. */
inline UltrasoundImageType::Pointer
ExactUltrasound(const CTImageType *                  ct,
                const UltrasoundImageType *          grid,
                const itk::Transform<double, 3, 3> * t,
                const VectorType &                   beam)
{
  return ExactUltrasound(ct, grid, t, beam, 0.04, 90.0, 110.0, 12.0, 400.0);
}

/** An empty ultrasound grid of 1 mm voxels whose first voxel is at (ox, oy, oz) mm. */
inline UltrasoundImageType::Pointer
MakeUltrasoundGrid(unsigned nx, unsigned ny, unsigned nz, double ox, double oy, double oz)
{
  auto      grid = MakeImage<UltrasoundImageType>(nx, ny, nz, 1.0, 0.0f);
  PointType o;
  o[0] = ox;
  o[1] = oy;
  o[2] = oz;
  grid->SetOrigin(o);
  return grid;
}

inline itk::LC2Metric::Pointer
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

} // namespace ultrasound_test

#endif
