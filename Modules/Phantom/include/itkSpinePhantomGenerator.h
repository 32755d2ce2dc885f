/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpinePhantomGenerator_h
#define itkSpinePhantomGenerator_h

#include "SpineRegPhantomExport.h"
#include "itkObject.h"
#include "itkObjectFactory.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegTypes.h"

#include <array>
#include <map>
#include <string>
#include <vector>

namespace itk
{
/** \class SpinePhantomGenerator
 * \brief A parametric lumbar spine, rendered analytically into a CT (HU), a
 * VerSe label map and, on any grid and at any poses, into material volumes.
 *
 * Each vertebra (a subset of L1..L5, labels 20..24) is a union of analytic
 * shapes in its own frame (origin at the centre of the vertebral body, x to the
 * patient's left, y posterior, z superior, as LPS): the vertebral body (an
 * elliptic cylinder with a concave waist and rounded rims), pedicles, laminae,
 * spinous process, transverse processes and superior/inferior articular
 * processes (the facets of neighbours nearly touch). Every shape is a signed
 * distance function; a cortical shell (CorticalThicknessMM) surrounds the
 * cancellous core. Intervertebral discs (annulus and nucleus) fill the space
 * between neighbouring endplates. Soft tissue follows the spine's centreline:
 * erector spinae and psoas muscles, intermuscular fat behind the spine, the
 * spinal canal (CSF), visceral soft tissue, a subcutaneous fat layer, skin and
 * an elliptic body outline with air outside.
 *
 * The vertebrae form a chain: each one sits below its upper neighbour, its
 * orientation about the left-right axis changing by
 * CurvatureDegrees / (number of levels - 1) per level (lordosis for positive
 * values, the curve convex anteriorly), the whole spine centred at the CT
 * origin's physical point (0, 0, 0). Optional per-vertebra rigid
 * perturbations (SetVertebraPerturbation) move a vertebra in CT space about
 * its centre.
 *
 * Voxels are evaluated at their centres, multithreaded over slices, each
 * vertebra only inside its own bounding box. CT noise is Gaussian with
 * NoiseSigmaHU, drawn from a std::mt19937 seeded per slice from Seed, so the
 * CT depends only on the parameters, never on the number of threads.
 * Origin, spacing and direction: the grid covers the field of view (centred on
 * the spine) along the axes of Direction with the given Spacing.
 *
 * GenerateMaterialVolumes() renders the INTRAOPERATIVE anatomy on any grid:
 * the bone of vertebra v at world point p is the CT-space shape at
 * truth.Vertebrae[v](p), the soft tissue is that at truth.Global(p). The
 * acquisition simulators then never see the CT's voxelization.
 *
 * \ingroup SpineRegPhantom
 */
class SpineRegPhantom_EXPORT SpinePhantomGenerator : public Object
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(SpinePhantomGenerator);

  using Self = SpinePhantomGenerator;
  using Superclass = Object;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(SpinePhantomGenerator, Object);

  using CTImageType = spinereg::CTImageType;
  using LabelImageType = spinereg::LabelImageType;
  using RigidTransformType = spinereg::RigidTransformType;
  using MaterialImageType = Image<float, 3>;
  using TissueImageType = Image<unsigned char, 3>;
  using PointType = Point<double, 3>;
  using SpacingType = Vector<double, 3>;
  using DirectionType = Matrix<double, 3, 3>;

  /** Tissue classes (values of GenerateTissueMap()). */
  enum class Tissue : unsigned char
  {
    Air = 0,
    Skin,
    Fat,
    Muscle,
    SoftTissue,
    CerebrospinalFluid,
    DiscAnnulus,
    DiscNucleus,
    CancellousBone,
    CorticalBone
  };
  static constexpr unsigned NumberOfTissues = 10;

  /** Full: default spacing 0.7 x 0.7 x 1.0 mm over the whole body outline
   * (a few hundred voxels per axis). Small: 2 mm spacing, the field of view
   * cropped to the spine with some posterior air (a few tens of voxels per
   * axis; for tests, well under a second). */
  enum class SizePreset
  {
    Full,
    Small
  };

  /** Material densities of a rendered anatomy, on the grid that was asked for. */
  struct MaterialVolumes
  {
    /** Water-equivalent soft-tissue density (g/cm^3): 1 for water, 0 for air. */
    MaterialImageType::Pointer SoftTissue;
    /** Density (g/cm^3) of ICRU-44 cortical-bone material (1.92 g/cm^3 when
     * the voxel is solid cortical bone). */
    MaterialImageType::Pointer Bone;
  };

  /** Sets Spacing and the field of view to those of the preset. */
  void
  SetPreset(SizePreset preset);
  itkGetConstMacro(Preset, SizePreset);

  /** Voxel spacing of the CT (mm); the preset's spacing unless set after it. */
  itkSetMacro(Spacing, SpacingType);
  itkGetConstReferenceMacro(Spacing, SpacingType);

  /** Direction matrix of the CT grid (orthonormal); identity by default. */
  void
  SetDirection(const DirectionType & direction);
  itkGetConstReferenceMacro(Direction, DirectionType);

  /** Levels as labels (VerSe: L1 = 20 ... L5 = 24), first <= last. */
  void
  SetLevels(int firstLabel, int lastLabel);
  /** Levels by name: "L1-L5", "L2-L4", "L3". Throws on anything else. */
  void
  SetLevels(const std::string & levels);
  itkGetConstMacro(FirstLevel, int);
  itkGetConstMacro(LastLevel, int);

  /** Total sagittal curvature (degrees) spread evenly over the joints between
   * the levels; positive is lordosis. |value| <= 90. */
  itkSetMacro(CurvatureDegrees, double);
  itkGetConstMacro(CurvatureDegrees, double);

  /** Standard deviation of the Gaussian CT noise (HU); 0 for none. */
  itkSetMacro(NoiseSigmaHU, double);
  itkGetConstMacro(NoiseSigmaHU, double);

  /** Seed of the CT noise. */
  itkSetMacro(Seed, unsigned int);
  itkGetConstMacro(Seed, unsigned int);

  /** Thickness of the cortical shell (mm). The shell used for the voxels is at
   * least 0.6 of the largest spacing, so that it stays closed on coarse grids. */
  itkSetMacro(CorticalThicknessMM, double);
  itkGetConstMacro(CorticalThicknessMM, double);

  /** Work units for the multithreaded loops; 0 uses ITK's default. */
  itkSetMacro(NumberOfWorkUnits, unsigned int);
  itkGetConstMacro(NumberOfWorkUnits, unsigned int);

  /** A rigid motion of one vertebra in CT space (a map of CT points, applied
   * after the curvature chain); nullptr removes it. */
  void
  SetVertebraPerturbation(int label, const RigidTransformType * perturbation);
  void
  ClearVertebraPerturbations();

  /** Builds the CT and the label map. Throws on bad parameters. */
  void
  Update();

  /** Outputs of Update(). */
  CTImageType *
  GetCT() const;
  LabelImageType *
  GetLabels() const;
  /** Label -> physical centre of the vertebral body in CT space (needs no Update()). */
  std::map<int, PointType>
  GetVertebraCenters() const;
  /** The labels of the levels, superior first. */
  std::vector<int>
  GetVertebraLabels() const;
  /** The map from a vertebra's own frame (body centre, x left, y posterior, z
   * superior) to CT space, with centre (0,0,0) of the local frame. */
  RigidTransformType::Pointer
  GetVertebraTransform(int label) const;
  /** Axis-aligned CT-space bounding box of one vertebra's bone. */
  void
  GetVertebraBoundingBox(int label, PointType & lower, PointType & upper) const;
  /** Axis-aligned CT-space box holding the body outline over the spine's
   * height plus `marginZ` mm above and below. */
  void
  GetBodyBoundingBox(double marginZ, PointType & lower, PointType & upper) const;

  /** Renders the intraoperative anatomy on the grid of worldGrid (its origin,
   * spacing, direction and largest possible region): vertebra v's bone at p is
   * the CT shape at truth.Vertebrae[v](p), soft tissue that at
   * truth.Global(p). truth.Vertebrae must hold every level (or be empty: then
   * Global is used for every vertebra). `supersampling` (1..4) sub-samples
   * per axis and voxel average the densities (partial volume). */
  MaterialVolumes
  GenerateMaterialVolumes(const ImageBase<3> *        worldGrid,
                          const spinereg::CaseTruth & truth,
                          unsigned int                supersampling = 1) const;

  /** The tissue class (Tissue) and vertebra label of every voxel of
   * worldGrid, placed as in GenerateMaterialVolumes(); `labels` may be null. */
  TissueImageType::Pointer
  GenerateTissueMap(const ImageBase<3> *        worldGrid,
                    const spinereg::CaseTruth & truth,
                    LabelImageType::Pointer *   labels = nullptr) const;

  /** Nominal CT number of a tissue (HU), before noise. */
  static double
  GetNominalHU(Tissue tissue);
  static const char *
  GetTissueName(Tissue tissue);
  /** Water-equivalent soft-tissue density and cortical-bone density (g/cm^3)
   * of a tissue, as used by GenerateMaterialVolumes(). */
  static void
  GetMaterialDensities(Tissue tissue, double & softTissue, double & bone);

protected:
  SpinePhantomGenerator();
  ~SpinePhantomGenerator() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  void
  CheckParameters() const;

  SizePreset    m_Preset{ SizePreset::Full };
  SpacingType   m_Spacing;
  DirectionType m_Direction;
  int           m_FirstLevel{ 20 };
  int           m_LastLevel{ 24 };
  double        m_CurvatureDegrees{ 20.0 };
  double        m_NoiseSigmaHU{ 15.0 };
  unsigned int  m_Seed{ 1 };
  double        m_CorticalThicknessMM{ 1.2 };
  unsigned int  m_NumberOfWorkUnits{ 0 };

  std::map<int, RigidTransformType::Pointer> m_Perturbations;

  CTImageType::Pointer    m_CT;
  LabelImageType::Pointer m_Labels;
};

} // namespace itk

#endif
