/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundAcquisitionSimulator.h"

#include "itkSpineRegIO.h"
#include "itkSpineRegRigidPose.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace
{
using Sim = itk::UltrasoundAcquisitionSimulator;
using Tissue = itk::SpinePhantomGenerator::Tissue;

itk::SpinePhantomGenerator::Pointer
SmallPhantom()
{
  auto gen = itk::SpinePhantomGenerator::New();
  gen->SetPreset(itk::SpinePhantomGenerator::SizePreset::Small);
  gen->SetLevels("L2-L4");
  gen->SetCurvatureDegrees(10.0);
  return gen;
}

itk::spinereg::CaseTruth
SmallTruth(const itk::SpinePhantomGenerator * gen)
{
  itk::spinereg::CaseTruth truth;
  itk::Point<double, 3>    c;
  c.Fill(0.0);
  truth.Global = itk::spinereg::MakeRigidTransform(c, 0.02, -0.03, 0.01, 2.0, -1.0, 1.5);
  for (int l : gen->GetVertebraLabels())
  {
    truth.Vertebrae[l] = truth.Global;
  }
  return truth;
}

Sim::Pointer
MakeSim(const itk::SpinePhantomGenerator * gen, unsigned seed, unsigned threads = 0)
{
  auto sim = Sim::New();
  sim->SetPreset(Sim::SizePreset::Small);
  sim->SetGenerator(gen);
  sim->SetTruth(SmallTruth(gen));
  sim->SetSeed(seed);
  sim->SetNumberOfWorkUnits(threads);
  sim->Update();
  return sim;
}

bool
IsBone(unsigned char t)
{
  return t == static_cast<unsigned char>(Tissue::CancellousBone) ||
         t == static_cast<unsigned char>(Tissue::CorticalBone);
}
} // namespace

TEST(UltrasoundAcquisitionSimulator, GeometryAndFieldOfView)
{
  auto         gen = SmallPhantom();
  auto         sim = MakeSim(gen, 3);
  const auto * us = sim->GetOutput();
  const auto   size = us->GetLargestPossibleRegion().GetSize();
  EXPECT_NEAR(us->GetSpacing()[0], 1.6, 1e-12);
  EXPECT_GE(size[0], 40u);
  EXPECT_GE(size[2], 40u);
  // The beam is the grid's third axis, a unit vector pointing anterior (-y) up to the tilt and pose.
  const auto & b = sim->GetBeamDirection();
  EXPECT_NEAR(b.GetNorm(), 1.0, 1e-9);
  for (unsigned i = 0; i < 3; ++i)
  {
    EXPECT_NEAR(us->GetDirection()(i, 2), b[i], 1e-12);
  }
  EXPECT_LT(b[1], -0.95);
  // Freehand field of view: some voxels outside (0), everything inside is 1..255.
  const auto * p = us->GetBufferPointer();
  const auto   nv = us->GetLargestPossibleRegion().GetNumberOfPixels();
  size_t       zeros = 0;
  for (size_t v = 0; v < nv; ++v)
  {
    zeros += p[v] == 0;
  }
  EXPECT_GT(zeros, nv / 50);
  EXPECT_LT(zeros, nv / 3);
}

TEST(UltrasoundAcquisitionSimulator, BrightBoneShadowsAndSpeckle)
{
  auto         gen = SmallPhantom();
  auto         sim = MakeSim(gen, 5);
  const auto * us = sim->GetOutput();
  const auto * tm = sim->GetTissueMap();
  const auto   size = us->GetLargestPossibleRegion().GetSize();
  const long   nx = size[0], ny = size[1], nz = size[2];
  const auto * u = us->GetBufferPointer();
  const auto * t = tm->GetBufferPointer();
  double       sumSurf = 0, nSurf = 0, sumShadow = 0, nShadow = 0, sumMus = 0, sumMus2 = 0, nMus = 0;
  long         lines = 0;
  for (long j = 0; j < ny; ++j)
  {
    for (long i = 0; i < nx; ++i)
    {
      long hit = -1;
      for (long k = 0; k < nz; ++k)
      {
        const long v = i + nx * (j + ny * k);
        if (u[v] == 0)
        {
          continue; // outside the field of view (air above the skin, or beyond the sweep's edge)
        }
        if (IsBone(t[v]))
        {
          hit = k;
          break;
        }
        if (t[v] == static_cast<unsigned char>(Tissue::Muscle))
        {
          sumMus += u[v];
          sumMus2 += double(u[v]) * u[v];
          ++nMus;
        }
      }
      if (hit < 0 || u[i + nx * (j + ny * hit)] == 0)
      {
        continue;
      }
      ++lines;
      sumSurf += u[i + nx * (j + ny * hit)];
      ++nSurf;
      for (long k = hit + 4; k < nz; ++k)
      {
        sumShadow += u[i + nx * (j + ny * k)];
        ++nShadow;
      }
    }
  }
  ASSERT_GT(lines, 100);
  ASSERT_GT(nMus, 1000);
  const double muscle = sumMus / nMus;
  const double muscleStd = std::sqrt(sumMus2 / nMus - muscle * muscle);
  std::cout << "bone surface " << sumSurf / nSurf << ", muscle " << muscle << " +- " << muscleStd << ", shadow "
            << sumShadow / nShadow << std::endl;
  EXPECT_GT(sumSurf / nSurf, muscle + 30.0);     // bright bone surfaces
  EXPECT_LT(sumShadow / nShadow, muscle - 40.0); // acoustic shadows
  EXPECT_GT(muscleStd, 8.0);                     // speckle
}

TEST(UltrasoundAcquisitionSimulator, DeterministicAndThreadIndependent)
{
  auto         gen = SmallPhantom();
  auto         a = MakeSim(gen, 9, 1);
  auto         b = MakeSim(gen, 9, 2);
  auto         c = MakeSim(gen, 10, 2);
  const auto   nv = a->GetOutput()->GetLargestPossibleRegion().GetNumberOfPixels();
  const auto * pa = a->GetOutput()->GetBufferPointer();
  const auto * pb = b->GetOutput()->GetBufferPointer();
  const auto * pc = c->GetOutput()->GetBufferPointer();
  size_t       diffAB = 0, diffAC = 0;
  for (size_t v = 0; v < nv; ++v)
  {
    diffAB += pa[v] != pb[v];
    diffAC += pa[v] != pc[v];
  }
  EXPECT_EQ(diffAB, 0u);
  EXPECT_GT(diffAC, nv / 4);
}

TEST(UltrasoundAcquisitionSimulator, BadInput)
{
  auto sim = Sim::New();
  EXPECT_THROW(sim->Update(), itk::ExceptionObject); // no generator
  auto gen = SmallPhantom();
  sim->SetGenerator(gen);
  EXPECT_THROW(sim->Update(), itk::ExceptionObject); // no truth
  sim->SetTruth(SmallTruth(gen));
  sim->SetSpacingMM(0.0);
  EXPECT_THROW(sim->Update(), itk::ExceptionObject);
  sim->SetSpacingMM(1.6);
  sim->SetCenterLevel(24); // L5 is not in L2-L4
  EXPECT_THROW(sim->Update(), itk::ExceptionObject);
}

TEST(UltrasoundAcquisitionSimulator, WriteUltrasoundCase)
{
  const std::string dir = std::string(std::getenv("TMPDIR") ? std::getenv("TMPDIR") : "/tmp") + "/spinereg_us_case_" +
                          std::to_string(static_cast<long>(::getpid()));
  auto                                 gen = SmallPhantom();
  itk::spinereg::UltrasoundCaseOptions o;
  o.Seed = 4;
  itk::spinereg::WriteUltrasoundCase(dir, gen, SmallTruth(gen), true, o);
  auto us = itk::spinereg::ReadImage<itk::Image<unsigned char, 3>>(dir + "/us.nii.gz", "ultrasound");
  EXPECT_NEAR(us->GetSpacing()[1], 1.6, 1e-4);
  std::ifstream     in(dir + "/us.json");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  EXPECT_NE(text.find("\"beam_direction\""), std::string::npos);
  // The direction written into the NIfTI header carries the beam too.
  EXPECT_LT(us->GetDirection()(1, 2), -0.95);
  std::remove((dir + "/us.nii.gz").c_str());
  std::remove((dir + "/us.json").c_str());
  std::remove(dir.c_str());
  // A case directory without truth.json: a clear error.
  itk::spinereg::PhantomCaseOptions co;
  co.Preset = "small";
  EXPECT_THROW(itk::spinereg::WriteUltrasoundCase(dir + "_missing", co), itk::ExceptionObject);
}
