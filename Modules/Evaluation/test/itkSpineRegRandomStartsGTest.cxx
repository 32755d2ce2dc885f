/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegRandomStarts.h"

#include "itkSpineRegRigidPose.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

using namespace itk::spinereg;

TEST(RandomStarts, ReproducibleWithASeed)
{
  RandomStartGenerator a(7, 10.0, 10.0), b(7, 10.0, 10.0), other(8, 10.0, 10.0);
  bool                 differs = false;
  for (int k = 0; k < 20; ++k)
  {
    const auto oa = a.NextOffset(), ob = b.NextOffset(), oo = other.NextOffset();
    for (unsigned d = 0; d < 3; ++d)
    {
      EXPECT_EQ(oa.Angles[d], ob.Angles[d]);
      EXPECT_EQ(oa.Translation[d], ob.Translation[d]);
      differs = differs || oa.Translation[d] != oo.Translation[d];
    }
  }
  EXPECT_TRUE(differs) << "another seed gave the same starts";
  // Successive starts of one generator differ.
  RandomStartGenerator g(1, 10.0, 10.0);
  EXPECT_NE(g.NextOffset().Translation[0], g.NextOffset().Translation[0]);
  // The protocol's settings seed the same stream.
  EvaluationProtocol p;
  p.Seed = 7;
  RandomStartGenerator fromProtocol(p), direct(7, p.RangeMM, p.RangeDeg);
  EXPECT_EQ(fromProtocol.NextOffset().Angles[2], direct.NextOffset().Angles[2]);
  EXPECT_EQ(TrialSeed(p, 0), 8);
  EXPECT_EQ(TrialSeed(p, 4), 12);
}

TEST(RandomStarts, WithinRangeAndSpreadOverIt)
{
  const double         rangeMM = 6.0, rangeDeg = 4.0, rangeRad = rangeDeg * M_PI / 180.0;
  RandomStartGenerator g(3, rangeMM, rangeDeg);
  double               maxT = 0.0, maxA = 0.0, sumT = 0.0;
  const int            n = 2000;
  for (int k = 0; k < n; ++k)
  {
    const auto o = g.NextOffset();
    for (unsigned d = 0; d < 3; ++d)
    {
      ASSERT_LE(std::abs(o.Translation[d]), rangeMM);
      ASSERT_LE(std::abs(o.Angles[d]), rangeRad);
      maxT = std::max(maxT, std::abs(o.Translation[d]));
      maxA = std::max(maxA, std::abs(o.Angles[d]));
      sumT += o.Translation[d];
    }
  }
  // Uniform over the whole range, centred on 0 (mean of 6000 draws: std 6/sqrt(3)/sqrt(6000) = 0.045 mm).
  EXPECT_GT(maxT, 0.99 * rangeMM);
  EXPECT_GT(maxA, 0.99 * rangeRad);
  EXPECT_LT(std::abs(sumT / (3 * n)), 0.2);
  // Range 0: every start is the truth.
  RandomStartGenerator zero(5, 0.0, 0.0);
  const auto           o = zero.NextOffset();
  for (unsigned d = 0; d < 3; ++d)
  {
    EXPECT_EQ(o.Angles[d], 0.0);
    EXPECT_EQ(o.Translation[d], 0.0);
  }
  EXPECT_THROW(RandomStartGenerator(1, -1.0, 10.0), itk::ExceptionObject);
  EXPECT_THROW(RandomStartGenerator(1, 10.0, std::numeric_limits<double>::quiet_NaN()), itk::ExceptionObject);
}

TEST(RandomStarts, StartIsTruthThroughTheOffset)
{
  RigidTransformType::InputPointType c, centre;
  c[0] = 10;
  c[1] = -5;
  c[2] = 40;
  centre[0] = 2;
  centre[1] = 3;
  centre[2] = 90;
  const auto           truth = MakeRigidTransform(c, 0.05, -0.1, 0.2, 3, -4, 12);
  RandomStartGenerator g(11, 10.0, 10.0), same(11, 10.0, 10.0);
  const auto           start = g.NextStart(truth, centre);
  const auto           o = same.NextOffset();
  const auto           offset = MakeRigidTransform(
    centre, o.Angles[0], o.Angles[1], o.Angles[2], o.Translation[0], o.Translation[1], o.Translation[2]);
  // start(p) = truth(offset(p)) for any world point; at the centre the offset is its translation only.
  for (const auto & p : BoxCorners(c, centre))
  {
    EXPECT_LT((start->TransformPoint(p) - truth->TransformPoint(offset->TransformPoint(p))).GetNorm(), 1e-9);
  }
  itk::Vector<double, 3> t;
  for (unsigned d = 0; d < 3; ++d)
  {
    t[d] = o.Translation[d];
  }
  EXPECT_LT((start->TransformPoint(centre) - truth->TransformPoint(centre + t)).GetNorm(), 1e-9);
  EXPECT_THROW(g.NextStart(nullptr, centre), itk::ExceptionObject);
}
