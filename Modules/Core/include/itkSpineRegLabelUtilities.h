/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegLabelUtilities_h
#define itkSpineRegLabelUtilities_h

#include "SpineRegCoreExport.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegTypes.h"

#include <map>
#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** What a label map says about one vertebra. */
struct LabelInfo
{
  int              Label{ 0 };
  SizeValueType    NumberOfVoxels{ 0 };
  Point<double, 3> Centroid;   // physical
  Index<3>         LowerIndex; // index bounding box (inclusive)
  Index<3>         UpperIndex;
  PointListType    Corners; // 8 physical corners of the index box
};

/** One pass over the label map: every non-zero label with its voxel count,
 * physical centroid and bounding box, sorted by label value. */
SpineRegCore_EXPORT std::vector<LabelInfo>
                    ComputeLabelInfo(const LabelImageType * labels);

/** The entry for one label; throws if the label is absent (an empty label). */
SpineRegCore_EXPORT LabelInfo
GetLabelInfo(const LabelImageType * labels, int label);

/** Throws unless the label map and the image share size, origin, spacing and
 * direction (within 1e-4 of a voxel / 1e-6 for direction): "a label map that
 * does not match the CT". */
SpineRegCore_EXPORT void
CheckLabelMapMatches(const ImageBase<3> * image, const LabelImageType * labels);

/** Conventional vertebra names for VerSe-style label values: 1..7 C1-C7,
 * 8..19 T1-T12, 20..25 L1-L6, 26 sacrum; other values give "label N". */
SpineRegCore_EXPORT std::string
                    VertebraName(int label);

/** The label value for a name such as "L3" (VerSe convention), or -1. */
SpineRegCore_EXPORT int
VertebraLabelFromName(const std::string & name);

/** Whether a label map numbers lumbar vertebrae 1..5 (L1..L5, superior
 * first; the convention of lumbar-only data sets and of the independent
 * development cases) rather than VerSe's: every label present is in [1, 5]. */
SpineRegCore_EXPORT bool
IsLumbarOneToFive(const std::vector<LabelInfo> & present);

/** VertebraName for the labels of one map: L1..L5 for a lumbar 1..5 map
 * (IsLumbarOneToFive), VerSe names otherwise. */
SpineRegCore_EXPORT std::string
                    VertebraName(int label, const std::vector<LabelInfo> & present);

/** VertebraLabelFromName for the labels of one map: "L3" is 3 in a lumbar
 * 1..5 map, 22 (VerSe) otherwise; -1 for a name that is no vertebra. */
SpineRegCore_EXPORT int
VertebraLabelFromName(const std::string & name, const std::vector<LabelInfo> & present);

/** A TotalSegmentator (v2) label map with its vertebrae in VerSe's values:
 * 31 L1 ... 27 L5 -> 20 ... 24, 32 T12 ... 43 T1 -> 19 ... 8, 44 C7 ... 50
 * C1 -> 7 ... 1, the sacrum (25) and S1 (26) -> 26; every other class (the
 * organs) -> 0. Throws when no vertebra is there. */
SpineRegCore_EXPORT LabelImageType::Pointer
                    RelabelTotalSegmentatorVertebrae(const LabelImageType * labels);

} // namespace spinereg
} // namespace itk

#endif
