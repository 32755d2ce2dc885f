/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkGroupwiseTestHelpers.h"


using namespace groupwise_test;

// ---------------------------------------------------------------- compositing

TEST(VertebraCompositingFilter, IdentityReproducesTheCTOverlapTakesTheMaximumGapsGetTheFill)
{
  for (bool rotated : { false, true })
  {
    auto scene = MakeScene(1.0, rotated);
    auto p = IdentityBlocks(scene.Labels);
    auto f = itk::VertebraCompositingFilter::New();
    f->SetCT(scene.CT);
    f->SetLabelImage(scene.Labels);
    f->SetParameterization(p);
    f->SetOutputGridFromImage(scene.CT);
    f->Update();
    EXPECT_NEAR(f->GetEffectiveFillValue(), 30.0, 1e-6); // the median soft tissue of the boxes
    const CTImageType * out = f->GetOutput();
    size_t              checked = 0;
    for (itk::ImageRegionIteratorWithIndex<CTImageType> it(scene.CT, scene.CT->GetBufferedRegion()); !it.IsAtEnd();
         ++it)
    {
      if (scene.Labels->GetPixel(it.GetIndex()) != 0)
      {
        ASSERT_NEAR(out->GetPixel(it.GetIndex()), it.Get(), 1e-3) << it.GetIndex();
        ++checked;
      }
    }
    EXPECT_GT(checked, 10000u);
    EXPECT_EQ(f->GetOverlapImage()->GetPixel({ { 0, 0, 0 } }), 1);
  }

  auto scene = MakeScene();
  // Vertebra 21 (z 31..45) moved down by 12 mm in the world: T_21(p) = p + (0, 0, 12).
  auto p = BlocksWithVertebra21Shifted(scene.Labels, 12.0);
  auto f = MakeCompositor(scene, p);
  f->Update();
  const CTImageType * out = f->GetOutput();
  auto                at = [&](long i, long j, long k) {
    CTImageType::IndexType idx = { { i, j, k } };
    return out->GetPixel(idx);
  };
  auto ct = [&](long i, long j, long k) {
    CTImageType::IndexType idx = { { i, j, k } };
    return scene.CT->GetPixel(idx);
  };
  // z 19..24: both vertebrae; the maximum (21's 900 - 15 (j % 4) beats 20's <= 630).
  for (long k : { 19, 21, 24 })
  {
    for (long j : { 20, 23, 33 })
    {
      EXPECT_NEAR(at(30, j, k), std::max(ct(30, j, k), ct(30, j, k + 12)), 1e-3) << j << " " << k;
      EXPECT_NEAR(at(30, j, k), ct(30, j, k + 12), 1e-3);
    }
  }
  // z 12: vertebra 20's bone against 21's box soft tissue (30 HU): the bone stays.
  EXPECT_NEAR(at(30, 25, 12), ct(30, 25, 12), 1e-3);
  // z 40: left by 21, outside 20's box (z <= 26 + margin) and 21's box seen through T_21 (z >= 17): fill.
  EXPECT_NEAR(at(30, 30, 40), -42.0, 1e-6);
  // z 5 (below both boxes... 20's box starts at z 8) is a gap too, but still inside the CT.
  EXPECT_NEAR(at(30, 30, 5), -42.0, 1e-6);
  EXPECT_EQ(f->GetOverlapImage()->GetPixel({ { 30, 30, 5 } }), 1);

  // Row ranges: only the requested voxels are written; a grid beyond the CT has no overlap.
  std::vector<float>                      hu(out->GetBufferedRegion().GetNumberOfPixels(), 12345.0f);
  std::vector<unsigned char>              ov(hu.size(), 7);
  std::vector<const RigidTransformType *> t = { p->GetTransform(0), p->GetTransform(1) };
  f->Composite(
    t,
    hu.data(),
    ov.data(),
    [](itk::SizeValueType row, int & lo, int & hi) {
      lo = row % 2 ? 10 : 0;
      hi = row % 2 ? 20 : 0;
    },
    nullptr);
  const size_t row0 = 30 + 60 * 12, row1 = 31 + 60 * 12;
  EXPECT_EQ(hu[row0 * 60 + 15], 12345.0f);
  EXPECT_EQ(ov[row0 * 60 + 15], 7);
  EXPECT_EQ(hu[row1 * 60 + 9], 12345.0f);
  EXPECT_NEAR(hu[row1 * 60 + 15], out->GetBufferPointer()[row1 * 60 + 15], 1e-4);
  EXPECT_EQ(ov[row1 * 60 + 15], 1);

  auto far = f->GetOutput();
  (void)far;
  auto g = itk::VertebraCompositingFilter::New();
  g->SetCT(scene.CT);
  g->SetLabelImage(scene.Labels);
  g->SetParameterization(p);
  SetUnitGrid(g, { { 5, 5, 5 } }, Pt(500, 500, 500));
  g->Update();
  EXPECT_EQ(g->GetOverlapImage()->GetPixel({ { 2, 2, 2 } }), 0);
  EXPECT_NEAR(g->GetOutput()->GetPixel({ { 2, 2, 2 } }), g->GetEffectiveFillValue(), 1e-6);

  // Bad input: a block label absent from the label map; no label map.
  auto bad = Param::New();
  bad->SetBlocks({ 20, 23 }, { p->GetTransform(0), p->GetTransform(1) });
  g->SetParameterization(bad);
  EXPECT_THROW(g->Update(), itk::ExceptionObject);
  auto h = itk::VertebraCompositingFilter::New();
  h->SetCT(scene.CT);
  h->SetParameterization(p);
  h->SetOutputGridFromImage(scene.CT);
  EXPECT_THROW(h->Update(), itk::ExceptionObject);
}

TEST(VertebraCompositingFilter, SoftTissueBackgroundStaysBlocksCarryOnlyTheirVertebra)
{
  auto scene = MakeScene();
  // Vertebra 21 moved down by 12 mm in the world: T_21(p) = p + (0, 0, 12); the background stays (identity).
  auto p = BlocksWithVertebra21Shifted(scene.Labels, 12.0);
  auto identity = RigidTransformType::New();
  auto f = MakeCompositor(scene, p);
  f->SetBackgroundTransform(identity);
  f->SetInpaintBackground(false); // the vertebrae's background voxels get the fill
  f->Update();
  const CTImageType *    out = f->GetOutput();
  const auto             size = scene.CT->GetBufferedRegion().GetSize();
  const long             nz = static_cast<long>(size[2]);
  size_t                 movedBone = 0, keptSoftTissue = 0, vacated = 0;
  CTImageType::IndexType idx;
  for (long k = 0; k < nz; ++k)
  {
    for (long j = 0; j < static_cast<long>(size[1]); ++j)
    {
      for (long i = 0; i < static_cast<long>(size[0]); ++i)
      {
        idx = { { i, j, k } };
        const int   l = scene.Labels->GetPixel(idx);
        const float v = scene.CT->GetPixel(idx);
        // Background: the CT with every vertebra filled; block 20: its own voxels; block 21: its own voxels 12 mm up.
        float expected = l != 0 ? -42.0f : v;
        if (l == 20)
        {
          expected = std::max(expected, v);
        }
        if (k + 12 < nz)
        {
          CTImageType::IndexType up = { { i, j, k + 12 } };
          if (scene.Labels->GetPixel(up) == 21)
          {
            expected = std::max(expected, scene.CT->GetPixel(up));
            ++movedBone;
          }
        }
        if (l == 0 && expected == v)
        {
          ++keptSoftTissue;
        }
        if (l == 21 && expected == -42.0f)
        {
          ++vacated;
        }
        ASSERT_NEAR(out->GetPixel(idx), expected, 1e-3) << idx;
      }
    }
  }
  EXPECT_GT(movedBone, 1000u);
  EXPECT_GT(keptSoftTissue, 10000u);
  EXPECT_GT(vacated, 100u);
  // Switching the background off again restores the boxes' own soft tissue (a gap gets the fill).
  f->SetBackgroundTransform(nullptr);
  f->Update();
  EXPECT_NEAR(f->GetOutput()->GetPixel({ { 30, 30, 5 } }), -42.0, 1e-6);
}

TEST(VertebraCompositingFilter, TheSameBitsOnAnyNumberOfWorkUnitsAndAsComposite)
{
  auto scene = MakeScene();
  auto p = BlocksWithVertebra21Shifted(scene.Labels, 7.5);
  auto background = RigidTransformType::New();
  background->SetOffset(itk::Vector<double, 3>(0.4));
  std::vector<float>         hu1;
  std::vector<unsigned char> overlap1;
  for (unsigned units : { 1u, 3u, 7u })
  {
    auto f = MakeCompositor(scene, p);
    f->SetBackgroundTransform(background);
    f->SetTissueShellMM(2.0);
    f->SetNumberOfWorkUnits(units);
    f->Update();
    const auto                 n = f->GetOutput()->GetBufferedRegion().GetNumberOfPixels();
    std::vector<float>         hu(f->GetOutput()->GetBufferPointer(), f->GetOutput()->GetBufferPointer() + n);
    std::vector<unsigned char> overlap(f->GetOverlapImage()->GetBufferPointer(),
                                       f->GetOverlapImage()->GetBufferPointer() + n);
    if (units == 1)
    {
      hu1 = hu;
      overlap1 = overlap;
      // The engine the metrics call, on the global threader, gives the filter's voxels.
      std::vector<const RigidTransformType *> transforms;
      for (unsigned b = 0; b < p->GetNumberOfBlocks(); ++b)
      {
        transforms.push_back(p->GetTransform(b));
      }
      std::vector<float>         direct(n);
      std::vector<unsigned char> directOverlap(n);
      f->Composite(transforms, direct.data(), directOverlap.data(), {}, nullptr);
      EXPECT_TRUE(direct == hu1);
      EXPECT_TRUE(directOverlap == overlap1);
      continue;
    }
    EXPECT_TRUE(hu == hu1) << units << " work units";
    EXPECT_TRUE(overlap == overlap1) << units << " work units";
  }
}

TEST(VertebraCompositingFilter, ATissueShellMovesWithItsVertebra)
{
  auto scene = MakeScene();
  // Soft tissue of 30 + k HU (k: the z index): tissue moved from 12 voxels higher is brighter.
  SetSoftTissueRamp(scene, 30.0f, 2);
  auto p = BlocksWithVertebra21Shifted(scene.Labels, 12.0);
  auto identity = RigidTransformType::New();
  auto f = MakeCompositor(scene, p);
  f->SetBackgroundTransform(identity);
  f->SetInpaintBackground(false);
  f->SetTissueShellMM(1.0); // one voxel
  f->Update();
  const CTImageType * out = f->GetOutput();
  const long          n = 60;
  auto                label = [&](long i, long j, long k) {
    return (i < 0 || j < 0 || k < 0 || i >= n || j >= n || k >= n) ? 0 : scene.Labels->GetPixel({ { i, j, k } });
  };
  size_t carried = 0, notCarried = 0;
  for (long k = 0; k + 12 < n; ++k)
    for (long j = 0; j < n; ++j)
      for (long i = 0; i < n; ++i)
      {
        if (label(i, j, k) != 0 || label(i, j, k + 12) != 0)
        {
          continue;
        }
        // The source voxel 12 higher: next to vertebra 21 (one 6-neighbour step), or at least 3 steps away.
        const long u = k + 12;
        const bool next = label(i - 1, j, u) == 21 || label(i + 1, j, u) == 21 || label(i, j - 1, u) == 21 ||
                          label(i, j + 1, u) == 21 || label(i, j, u - 1) == 21 || label(i, j, u + 1) == 21;
        bool far = true;
        for (long dk = -2; dk <= 2 && far; ++dk)
          for (long dj = -2; dj <= 2 && far; ++dj)
            for (long di = -2; di <= 2 && far; ++di)
              far = label(i + di, j + dj, u + dk) != 21;
        const float v = out->GetPixel({ { i, j, k } });
        if (next)
        {
          ASSERT_NEAR(v, 30.0f + static_cast<float>(u), 1e-3) << i << " " << j << " " << k;
          ++carried;
        }
        else if (far)
        {
          ASSERT_NEAR(v, 30.0f + static_cast<float>(k), 1e-3) << i << " " << j << " " << k;
          ++notCarried;
        }
      }
  EXPECT_GT(carried, 500u);
  EXPECT_GT(notCarried, 10000u);
  // Without the shell the same voxels show the background.
  f->SetTissueShellMM(0.0);
  f->Update();
  EXPECT_NEAR(f->GetOutput()->GetPixel({ { 17, 30, 21 } }), 30.0 + 21.0, 1e-3);
}

TEST(VertebraCompositingFilter, TheBackgroundInpaintsTheTissueShellTheBlocksCarry)
{
  auto scene = MakeScene();
  SetSoftTissueRamp(scene, 10.0f, 0); // soft tissue 10 + i HU
  // The bone's partial-volume rim that a tight label map leaves outside it:
  // 200 HU on the unlabelled voxels one 6-neighbour step from vertebra 21.
  const long n = 60;
  auto       label = [&](long i, long j, long k) {
    return (i < 0 || j < 0 || k < 0 || i >= n || j >= n || k >= n) ? 0 : scene.Labels->GetPixel({ { i, j, k } });
  };
  size_t rim = 0;
  for (long k = 0; k < n; ++k)
    for (long j = 0; j < n; ++j)
      for (long i = 0; i < n; ++i)
        if (label(i, j, k) == 0 && (label(i - 1, j, k) == 21 || label(i + 1, j, k) == 21 || label(i, j - 1, k) == 21 ||
                                    label(i, j + 1, k) == 21 || label(i, j, k - 1) == 21 || label(i, j, k + 1) == 21))
        {
          scene.CT->SetPixel({ { i, j, k } }, 200.0f);
          ++rim;
        }
  ASSERT_GT(rim, 500u);
  // Vertebra 21 (CT z 31..45) shown 12 mm lower, carrying a 2 mm shell.
  auto p = BlocksWithVertebra21Shifted(scene.Labels, 12.0);
  auto identity = RigidTransformType::New();
  auto f = MakeCompositor(scene, p);
  f->SetBackgroundTransform(identity);
  f->SetTissueShellMM(2.0);
  f->Update();
  auto at = [&](long i, long j, long k) { return f->GetOutput()->GetPixel({ { i, j, k } }); };
  // The rim moved with its vertebra (next to its x faces i 18 and 42, z 40 -> 28).
  EXPECT_NEAR(at(17, 30, 28), 200.0, 1e-3);
  EXPECT_NEAR(at(43, 30, 28), 200.0, 1e-3);
  // At its old place (beyond the moved bone's shell, world z <= 35) the background no
  // longer holds it: the tissue around, inpainted from outside the shell (10 + i).
  for (long k : { 38, 40, 44 })
  {
    for (long i : { 16, 17, 43, 44 })
    {
      EXPECT_GE(at(i, 30, k), 10.0 + 15.0 - 1e-3) << i << " " << k;
      EXPECT_LE(at(i, 30, k), 10.0 + 45.0 + 1e-3) << i << " " << k;
      EXPECT_NE(at(i, 30, k), 10.0f + static_cast<float>(i)) << i << " " << k;
    }
  }
  // Three voxels out, beyond the shell, the tissue is the CT's.
  EXPECT_NEAR(at(15, 30, 40), 10.0 + 15.0, 1e-3);
  EXPECT_NEAR(at(45, 30, 40), 10.0 + 45.0, 1e-3);
  // Without the inpainting of the shell (no shell) the rim stays behind at the background pose.
  f->SetTissueShellMM(0.0);
  f->Update();
  EXPECT_NEAR(at(17, 30, 40), 200.0, 1e-3);
  EXPECT_NEAR(at(43, 30, 40), 200.0, 1e-3);
}

TEST(VertebraCompositingFilter, TheBackgroundFillsTheVertebraeWithTheSoftTissueAroundThem)
{
  auto scene = MakeScene();
  // Soft tissue of 10 + i HU (i: the x index), so each layer of the inpainting shows.
  SetSoftTissueRamp(scene, 10.0f, 0);
  // Vertebra 21 (CT z 31..45) shown 12 mm lower: its place above world z 33 is vacated.
  auto p = BlocksWithVertebra21Shifted(scene.Labels, 12.0);
  auto identity = RigidTransformType::New();
  auto f = MakeCompositor(scene, p);
  f->SetBackgroundTransform(identity);
  EXPECT_TRUE(f->GetInpaintBackground()); // the default
  f->Update();
  auto at = [&](long i, long j, long k) { return f->GetOutput()->GetPixel({ { i, j, k } }); };
  // Vertebra 21's x faces (i 18 and 42, inside in y and z): the first layer, the one known neighbour.
  EXPECT_NEAR(at(18, 30, 40), 27.0, 1e-4);
  EXPECT_NEAR(at(42, 30, 40), 53.0, 1e-4);
  // An edge voxel of its box: the mean of its three known neighbours (x 17: 27; y 19 and z 46: 28).
  EXPECT_NEAR(at(18, 20, 45), (27.0 + 28.0 + 28.0) / 3.0, 1e-4);
  // Inside: between the tissue on either side, rising with x; never the fill.
  EXPECT_GT(at(30, 30, 40), 27.0);
  EXPECT_LT(at(30, 30, 40), 53.0);
  EXPECT_LT(at(24, 30, 40), at(36, 30, 40));
  // Where vertebra 21's bone lies now (world z 19..33) it still wins the maximum.
  EXPECT_NEAR(at(30, 30, 25), scene.CT->GetPixel({ { 30, 30, 37 } }), 1e-3);
  // Without the inpainting the vacated place shows the fill.
  f->SetInpaintBackground(false);
  f->Update();
  EXPECT_NEAR(at(18, 30, 40), -42.0, 1e-6);
  EXPECT_NEAR(at(30, 30, 40), -42.0, 1e-6);
}

TEST(VertebraCompositingFilter, TheBackgroundSampledAtPrepareFollowsItsTransformWhenItChanges)
{
  // Prepare() samples the background once on the output grid; Composite()
  // reads that copy while the background transform is unchanged and samples
  // afresh once the transform has moved (the transform is read at every
  // Composite), giving what a filter prepared at the new pose gives.
  auto                     scene = MakeScene();
  auto                     p = BlocksWithVertebra21Shifted(scene.Labels, 6.0);
  const itk::SizeValueType n = scene.CT->GetBufferedRegion().GetNumberOfPixels();
  auto                     composite =
    [&](const itk::VertebraCompositingFilter * f, std::vector<float> & hu, std::vector<unsigned char> & ov) {
      hu.assign(n, 0.0f);
      ov.assign(n, 0);
      std::vector<const RigidTransformType *> t{ p->GetTransform(0), p->GetTransform(1) };
      f->Composite(t, hu.data(), ov.data(), itk::VertebraCompositingFilter::RowRangeFunctionType(), nullptr);
    };
  auto background = RigidTransformType::New();
  background->SetTranslation(Vec(1.5, 0.0, 3.0));
  auto f = MakeCompositor(scene, p);
  f->SetBackgroundTransform(background);
  f->Prepare();
  std::vector<float>         before, after, fresh;
  std::vector<unsigned char> ovBefore, ovAfter, ovFresh;
  composite(f, before, ovBefore);
  background->SetTranslation(Vec(-2.0, 0.5, -5.0));
  composite(f, after, ovAfter);
  auto moved = RigidTransformType::New();
  moved->SetTranslation(Vec(-2.0, 0.5, -5.0));
  auto g = MakeCompositor(scene, p);
  g->SetBackgroundTransform(moved);
  g->Prepare();
  composite(g, fresh, ovFresh);
  EXPECT_EQ(after, fresh);
  EXPECT_EQ(ovAfter, ovFresh);
  EXPECT_NE(before, after);
  EXPECT_NE(ovBefore, ovAfter); // the background's coverage moved with it
  // Back at the prepared pose: the prepared copy again, as before.
  background->SetTranslation(Vec(1.5, 0.0, 3.0));
  composite(f, after, ovAfter);
  EXPECT_EQ(after, before);
  EXPECT_EQ(ovAfter, ovBefore);
}

TEST(VertebraCompositingFilter, WithABackgroundTheOverlapIsItsCoverageAndTheBlocksBone)
{
  // An output grid reaching 10 mm beyond the CT's last slice (world z 40..69,
  // the CT ends at 59.5), the background at the identity, vertebra 21 moved
  // up by 20 mm: T_21(p) = p - (0, 0, 20). Beyond the CT, T_21 maps voxels
  // back into the CT (world z 60..79 -> CT 40..59) though only z 60..65 get
  // its bone (CT 40..45); the others are fill, no CT data. They must not
  // count as overlap, or the number of voxels LC2 is computed over (and
  // with it LC2) changes with the block poses: on the curved phantom that
  // scored the rigid pose above the true per-vertebra poses.
  auto scene = MakeScene();
  auto p = BlocksWithVertebra21Shifted(scene.Labels, -20.0);
  auto f = MakeCompositor(scene, p);
  SetUnitGrid(f, { { 60, 60, 30 } }, Pt(0, 0, 40));
  auto identity = RigidTransformType::New();
  f->SetBackgroundTransform(identity);
  f->Update();
  auto ov = [&](long i, long k) { return int(f->GetOverlapImage()->GetPixel({ { i, 30, k } })); };
  auto hu = [&](long i, long k) { return f->GetOutput()->GetPixel({ { i, 30, k } }); };
  EXPECT_EQ(ov(30, 10), 1); // world z 50: the background covers it
  EXPECT_EQ(ov(5, 19), 1);  // z 59: the CT's last slice
  for (long k = 20; k <= 25; ++k)
  {
    // z 60..65: vertebra 21's bone beyond the background's coverage: CT data.
    EXPECT_EQ(ov(30, k), 1) << k;
    EXPECT_NEAR(hu(30, k), scene.CT->GetPixel({ { 30, 30, k + 20 } }), 1e-3);
  }
  for (long k : { 26L, 27L, 29L })
  {
    // z 66, 67: inside 21's box (CT z <= 47) but not its bone; z 69: outside the box, inside the CT.
    EXPECT_EQ(ov(30, k), 0) << k;
    EXPECT_NEAR(hu(30, k), -42.0, 1e-6);
  }
  EXPECT_EQ(ov(5, 22), 0); // beside the vertebrae's boxes, beyond the CT
  // Without a background a voxel overlaps where any block maps it into the CT.
  f->SetBackgroundTransform(nullptr);
  f->Update();
  EXPECT_EQ(ov(30, 29), 1);
  EXPECT_EQ(ov(5, 22), 1);
}

TEST(VertebraPerturbation, MovesEachVertebraAndItsLabelsAndThePoseFollows)
{
  auto scene = MakeScene();
  // P_20: a whole-voxel shift (exact samples); P_21: 6 deg about z and a shift, about its centroid.
  const auto infos = itk::spinereg::ComputeLabelInfo(scene.Labels);
  ASSERT_EQ(infos.size(), 2u);
  auto p = Param::New();
  p->SetBlocks({ 20, 21 },
               { itk::spinereg::MakeRigidTransform(infos[0].Centroid, 0, 0, 0, 2.0, -1.0, 3.0),
                 itk::spinereg::MakeRigidTransform(infos[1].Centroid, 0, 0, 6.0 * kPi / 180.0, -1.0, 2.0, 0.0) });
  const auto out = itk::spinereg::PerturbVertebraeOnCTGrid(scene.CT, scene.Labels, p, 2);
  const auto one = itk::spinereg::PerturbVertebraeOnCTGrid(scene.CT, scene.Labels, p, 1);
  ASSERT_TRUE(out.CT && out.Labels);
  for (size_t v = 0; v < scene.CT->GetBufferedRegion().GetNumberOfPixels(); ++v)
  {
    ASSERT_EQ(out.CT->GetBufferPointer()[v], one.CT->GetBufferPointer()[v]); // any thread count
    ASSERT_EQ(out.Labels->GetBufferPointer()[v], one.Labels->GetBufferPointer()[v]);
  }
  // A vertebra's pose T (world -> CT) becomes P^-1 o T: the perturbed CT at T'(x) shows what the CT shows at T(x).
  auto       pose = itk::spinereg::MakeRigidTransform(Pt(30, 30, 30), 0.05, -0.03, 0.1, 4.0, -2.0, 1.0);
  const auto inverse = itk::spinereg::InvertRigid(pose);
  size_t     checked[2] = { 0, 0 }, labelled[2] = { 0, 0 };
  const auto size = scene.CT->GetBufferedRegion().GetSize();
  for (long k = 1; k + 1 < long(size[2]); ++k)
    for (long j = 1; j + 1 < long(size[1]); ++j)
      for (long i = 1; i + 1 < long(size[0]); ++i)
      {
        const CTImageType::IndexType idx = { { i, j, k } };
        const int                    l = scene.Labels->GetPixel(idx);
        if (l == 0)
        {
          continue;
        }
        bool interior = true; // two voxels from the vertebra's edge
        for (int d = 0; d < 3 && interior; ++d)
          for (int s : { -2, 2 })
          {
            auto nb = idx;
            nb[d] += s;
            interior =
              interior && scene.Labels->GetLargestPossibleRegion().IsInside(nb) && scene.Labels->GetPixel(nb) == l;
          }
        if (!interior)
        {
          continue;
        }
        const unsigned b = l == 20 ? 0u : 1u;
        PointType      ctPoint;
        scene.CT->TransformIndexToPhysicalPoint(idx, ctPoint);
        const PointType world = inverse->TransformPoint(ctPoint);
        const auto      moved = itk::spinereg::PerturbedVertebraPose(pose, p->GetTransform(b));
        const auto ci = out.CT->TransformPhysicalPointToContinuousIndex<double, double>(moved->TransformPoint(world));
        const CTImageType::IndexType near = { { std::lround(ci[0]), std::lround(ci[1]), std::lround(ci[2]) } };
        ASSERT_TRUE(out.Labels->GetLargestPossibleRegion().IsInside(near));
        labelled[b] += out.Labels->GetPixel(near) == l ? 1 : 0;
        if (b == 0)
        {
          // Whole-voxel shift: P^-1(p) is a voxel centre and the sample is exact.
          ASSERT_NEAR(ci[0], near[0], 1e-6);
          ASSERT_NEAR(out.CT->GetPixel(near), scene.CT->GetPixel(idx), 1e-3) << idx;
        }
        ++checked[b];
      }
  EXPECT_GT(checked[0], 1000u);
  EXPECT_GT(checked[1], 1000u);
  EXPECT_EQ(labelled[0], checked[0]);
  EXPECT_EQ(labelled[1], checked[1]);
  // Soft tissue stays; the label counts are kept (up to the rotation's nearest-neighbour rounding).
  EXPECT_NEAR(out.CT->GetPixel({ { 5, 5, 5 } }), 30.0, 1e-6);
  const auto moved = itk::spinereg::ComputeLabelInfo(out.Labels);
  ASSERT_EQ(moved.size(), 2u);
  EXPECT_EQ(moved[0].NumberOfVoxels, infos[0].NumberOfVoxels);
  EXPECT_NEAR(double(moved[1].NumberOfVoxels) / infos[1].NumberOfVoxels, 1.0, 0.03);
  // The centroid of vertebra 20 moved by P^-1: -(2, -1, 3) mm.
  EXPECT_NEAR(moved[0].Centroid[0] - infos[0].Centroid[0], -2.0, 1e-6);
  EXPECT_NEAR(moved[0].Centroid[1] - infos[0].Centroid[1], 1.0, 1e-6);
  EXPECT_NEAR(moved[0].Centroid[2] - infos[0].Centroid[2], -3.0, 1e-6);
  // Bad input.
  auto missing = Param::New();
  missing->SetBlocks({ 20, 33 }, { RigidTransformType::New(), RigidTransformType::New() });
  EXPECT_THROW(itk::spinereg::PerturbVertebraeOnCTGrid(scene.CT, scene.Labels, missing, 1), itk::ExceptionObject);
  EXPECT_THROW(itk::spinereg::PerturbVertebraeOnCTGrid(scene.CT, nullptr, p, 1), itk::ExceptionObject);
}
