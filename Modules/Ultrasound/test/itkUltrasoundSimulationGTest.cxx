/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundTestHelpers.h"


using namespace ultrasound_test;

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
