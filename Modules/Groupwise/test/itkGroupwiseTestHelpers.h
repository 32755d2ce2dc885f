/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkGroupwiseTestHelpers_h
#define itkGroupwiseTestHelpers_h

// The synthetic scenes, blocks, compositors and metrics shared by the
// Groupwise module's tests.
#include "itkBCLC2Metric.h"
#include "itkBiomechanicalConstraintTerm.h"
#include "itkGroupwiseLC2Metric.h"
#include "itkLC2Metric.h"
#include "itkPatchLC2.h"
#include "itkSpineRegGroupwiseRegistration.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegVertebraPerturbation.h"
#include "itkUltrasoundSimulationFilter.h"
#include "itkVertebraCompositingFilter.h"
#include "itkVertebraRigidParameterization.h"

#include "itkAffineTransform.h"
#include "itkImageRegionIteratorWithIndex.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>

namespace groupwise_test
{
using itk::spinereg::CTImageType;
using itk::spinereg::LabelImageType;
using itk::spinereg::RigidTransformType;
using itk::spinereg::UltrasoundImageType;
using PointType = itk::Point<double, 3>;
using VectorType = itk::Vector<double, 3>;
using Param = itk::VertebraRigidParameterization;
using Term = itk::BiomechanicalConstraintTerm;

constexpr double kPi = 3.14159265358979323846;

inline PointType
Pt(double x, double y, double z)
{
  PointType p;
  p[0] = x;
  p[1] = y;
  p[2] = z;
  return p;
}
inline VectorType
Vec(double x, double y, double z)
{
  VectorType v;
  v[0] = x;
  v[1] = y;
  v[2] = z;
  return v;
}

/** A CT with two box "vertebrae" (labels 20, 21) in soft tissue of 30 HU. */
struct Scene
{
  CTImageType::Pointer    CT;
  LabelImageType::Pointer Labels;
};

inline Scene
MakeScene(double spacing = 1.0, bool rotatedDirection = false)
{
  Scene s;
  s.CT = CTImageType::New();
  s.Labels = LabelImageType::New();
  CTImageType::RegionType region;
  CTImageType::SizeType   size = { { 60, 60, 60 } };
  region.SetSize(size);
  CTImageType::SpacingType sp;
  sp.Fill(spacing);
  for (auto * img :
       { static_cast<itk::ImageBase<3> *>(s.CT.GetPointer()), static_cast<itk::ImageBase<3> *>(s.Labels.GetPointer()) })
  {
    img->SetRegions(region);
    img->SetSpacing(sp);
    if (rotatedDirection)
    {
      CTImageType::DirectionType d;
      d.Fill(0.0);
      d(0, 1) = 1.0;
      d(1, 0) = -1.0;
      d(2, 2) = 1.0;
      img->SetDirection(d);
      img->SetOrigin(Pt(0.0, 59.0 * spacing, 0.0));
    }
  }
  s.CT->Allocate();
  s.Labels->Allocate();
  for (itk::ImageRegionIteratorWithIndex<CTImageType> it(s.CT, region); !it.IsAtEnd(); ++it)
  {
    const auto i = it.GetIndex();
    float      v = 30.0f;
    int        l = 0;
    const bool inXY = i[0] >= 18 && i[0] <= 42 && i[1] >= 20 && i[1] <= 40;
    if (inXY && i[2] >= 10 && i[2] <= 24)
    {
      v = 600.0f + 10.0f * (i[0] % 3) + 20.0f * (i[2] % 2);
      l = 20;
    }
    else if (inXY && i[2] >= 31 && i[2] <= 45)
    {
      v = 900.0f - 15.0f * (i[1] % 4);
      l = 21;
    }
    it.Set(v);
    s.Labels->SetPixel(i, static_cast<unsigned char>(l));
  }
  return s;
}

/** Three passes of a 3-voxel box filter along each axis (a smooth, bone-like edge). */
inline void
Smooth(CTImageType * img)
{
  const auto         n = img->GetBufferedRegion().GetSize();
  const long         st[3] = { 1, long(n[0]), long(n[0] * n[1]) };
  float *            p = img->GetBufferPointer();
  std::vector<float> tmp(n[0] * n[1] * n[2]);
  for (int pass = 0; pass < 3; ++pass)
  {
    for (int a = 0; a < 3; ++a)
    {
      std::copy(p, p + tmp.size(), tmp.begin());
      for (long k = 0; k < long(n[2]); ++k)
        for (long j = 0; j < long(n[1]); ++j)
          for (long i = 0; i < long(n[0]); ++i)
          {
            const long idx[3] = { i, j, k };
            const long v = i + st[1] * j + st[2] * k;
            const long lo = idx[a] > 0 ? v - st[a] : v, hi = idx[a] + 1 < long(n[a]) ? v + st[a] : v;
            p[v] = (tmp[lo] + tmp[v] + tmp[hi]) / 3.0f;
          }
    }
  }
}

inline Param::Pointer
IdentityBlocks(const LabelImageType * labels)
{
  auto p = Param::New();
  p->InitializeFromPose(itk::spinereg::ComputeLabelInfo(labels), nullptr);
  return p;
}

/** Identity blocks but vertebra 21's (the second block), shifted along the
 * world z axis: T_21(p) = p + (0, 0, dz). */
inline Param::Pointer
BlocksWithVertebra21Shifted(const LabelImageType * labels, double dz)
{
  auto p = IdentityBlocks(labels);
  auto q = p->GetParameters();
  q[6 + 5] = dz;
  p->SetParameters(q);
  return p;
}

/** Gives the scene's soft tissue (unlabelled voxels) base + index[axis] HU, so
 * that where a voxel's value came from shows in the composed CT. */
inline void
SetSoftTissueRamp(const Scene & s, float base, unsigned axis)
{
  for (itk::ImageRegionIteratorWithIndex<CTImageType> it(s.CT, s.CT->GetBufferedRegion()); !it.IsAtEnd(); ++it)
  {
    if (s.Labels->GetPixel(it.GetIndex()) == 0)
    {
      it.Set(base + static_cast<float>(it.GetIndex()[axis]));
    }
  }
}

/** A compositing filter of the scene's blocks on the CT's grid, fill -42 HU, box margins 2 mm. */
inline itk::VertebraCompositingFilter::Pointer
MakeCompositor(const Scene & s, Param * p)
{
  auto f = itk::VertebraCompositingFilter::New();
  f->SetCT(s.CT);
  f->SetLabelImage(s.Labels);
  f->SetParameterization(p);
  f->SetOutputGridFromImage(s.CT);
  f->SetAutomaticFillValue(false);
  f->SetFillValue(-42.0);
  f->SetBoxMarginMM(2.0);
  return f;
}

/** An output grid of 1 mm voxels, identity direction. */
inline void
SetUnitGrid(itk::VertebraCompositingFilter * f, const CTImageType::SizeType & size, const PointType & origin)
{
  CTImageType::SpacingType sp;
  sp.Fill(1.0);
  CTImageType::DirectionType dir;
  dir.SetIdentity();
  f->SetOutputGrid(size, origin, sp, dir);
}

/** Rotation matrix of a rotation vector. */
inline itk::Matrix<double, 3, 3>
ExpSO3(const VectorType & r)
{
  const double              th = r.GetNorm();
  itk::Matrix<double, 3, 3> k, m;
  k.Fill(0.0);
  m.SetIdentity();
  if (th < 1e-15)
  {
    return m;
  }
  const VectorType a = r / th;
  k(0, 1) = -a[2];
  k(0, 2) = a[1];
  k(1, 0) = a[2];
  k(1, 2) = -a[0];
  k(2, 0) = -a[1];
  k(2, 1) = a[0];
  const itk::Matrix<double, 3, 3> k2 = k * k;
  for (int i = 0; i < 3; ++i)
  {
    for (int j = 0; j < 3; ++j)
    {
      m(i, j) += std::sin(th) * k(i, j) + (1.0 - std::cos(th)) * k2(i, j);
    }
  }
  return m;
}

/** Block transform T_1 with T_0 = identity such that Q = T_0 o T_1^-1 has
 * rotation vector rv and moves the reference point r by t. */
inline RigidTransformType::Pointer
BlockFromRelativeMotion(const PointType & r, const VectorType & t, const VectorType & rv, const PointType & centre)
{
  auto q = itk::AffineTransform<double, 3>::New();
  q->SetMatrix(ExpSO3(rv));
  q->SetCenter(r);
  q->SetTranslation(t);
  auto inv = itk::AffineTransform<double, 3>::New();
  q->GetInverse(inv);
  return itk::spinereg::ToRigidTransform(inv, centre);
}

/** A synthetic ultrasound: the simulation of `ct` on a 50^3 grid inside it, plus mapped CT, plus noise. */
inline UltrasoundImageType::Pointer
MakeUltrasound(const CTImageType * ct, unsigned seed = 3)
{
  auto                            grid = UltrasoundImageType::New();
  UltrasoundImageType::RegionType region;
  UltrasoundImageType::SizeType   size = { { 50, 50, 50 } };
  region.SetSize(size);
  grid->SetRegions(region);
  grid->SetOrigin(Pt(5, 5, 2));
  grid->Allocate();
  auto f = itk::UltrasoundSimulationFilter::New();
  f->SetInput(ct);
  f->SetReferenceImage(grid);
  f->SetBeamDirection(Vec(0, 0, 1));
  f->Update();
  std::mt19937                     rng(seed);
  std::normal_distribution<double> n(0.0, 0.02);
  const float *                    r = f->GetReflectionOutput()->GetBufferPointer();
  const float *                    m = f->GetMappedCTOutput()->GetBufferPointer();
  const unsigned char *            c = f->GetLabelOutput()->GetBufferPointer();
  float *                          u = grid->GetBufferPointer();
  for (size_t v = 0; v < region.GetNumberOfPixels(); ++v)
  {
    double x = 0.8 * r[v] + 0.0003 * m[v] + 0.5;
    if (c[v] == itk::spinereg::UltrasoundOccluded)
    {
      x = 0.1;
    }
    else if (c[v] == itk::spinereg::UltrasoundBoneInterface)
    {
      x = 1.5;
    }
    u[v] = static_cast<float>(x + n(rng));
  }
  return grid;
}

/** The rigid LC2 metric of the whole scene CT at `pose` (beam +z, 5 % overlap),
 * to compare the groupwise metric with. */
inline itk::LC2Metric::Pointer
MakeRigidLC2AtPose(const Scene & scene, const itk::spinereg::UltrasoundImageType * us, const RigidTransformType * pose)
{
  auto rigid = itk::LC2Metric::New();
  rigid->SetFixedImage(us);
  rigid->SetMovingImage(scene.CT);
  auto t = RigidTransformType::New();
  t->SetFixedParameters(pose->GetFixedParameters());
  t->SetParameters(pose->GetParameters());
  rigid->SetMovingTransform(t);
  rigid->SetBeamDirection(Vec(0, 0, 1));
  rigid->SetMinimumOverlapFraction(0.05);
  return rigid;
}

inline itk::GroupwiseLC2Metric::Pointer
MakeGroupwiseMetric(const Scene &                             s,
                    const UltrasoundImageType *               us,
                    Param *                                   p,
                    const itk::spinereg::RigidTransformType * background = nullptr)
{
  auto m = itk::GroupwiseLC2Metric::New();
  m->SetBackgroundTransform(background);
  m->SetFixedImage(us);
  m->SetMovingImage(s.CT);
  m->SetLabelImage(s.Labels);
  m->SetParameterization(p);
  m->SetBeamDirection(Vec(0, 0, 1));
  m->SetEvaluationShrinkFactor(1);
  m->SetMinimumOverlapFraction(0.05);
  m->SetAutomaticFillValue(false);
  m->SetFillValue(30.0);
  m->SetFitBoneInterfaceValue(false); // as LC2Metric's default: bone voxels take max U
  m->Initialize();
  return m;
}

} // namespace groupwise_test

#endif
